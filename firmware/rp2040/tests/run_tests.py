# Unit-test runner executed by the MicroPython interpreter itself:
#   micropython firmware/rp2040/tests/run_tests.py [module ...]
# Runs every test_* function of the test_*.py modules beside it; prints one line per test
# and a summary; exits 1 if anything failed. (pytest drives it: tests/test_firmware_unit.py)
import sys
import os

HERE = sys.path[0]
sys.path.insert(1, HERE + "/..")


def main(argv):
    names = argv or sorted(n[:-3] for n in os.listdir(HERE)
                           if n.startswith("test_") and n.endswith(".py"))
    passed = failed = 0
    for name in names:
        mod = __import__(name)
        for attr in sorted(dir(mod)):
            if not attr.startswith("test_"):
                continue
            fn = getattr(mod, attr)
            try:
                fn()
            except Exception as exc:
                failed += 1
                print("FAIL %s.%s: %r" % (name, attr, exc.args))
                sys.print_exception(exc)
            else:
                passed += 1
                print("ok   %s.%s" % (name, attr))
    print("%d passed, %d failed" % (passed, failed))
    return 1 if failed else 0


sys.exit(main(sys.argv[1:]))
