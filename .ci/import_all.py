"""Import every module under runtime/ and drivers/ (run by .ci/run under Python 3.8)."""
import importlib
import pkgutil
import sys

failed = []
count = 0
for pkg_name in ("runtime", "drivers"):
    pkg = importlib.import_module(pkg_name)
    for info in pkgutil.walk_packages(pkg.__path__, pkg_name + "."):
        if info.name.endswith(".__main__"):  # running it is the CLI, not an import
            continue
        count += 1
        try:
            importlib.import_module(info.name)
        except Exception as exc:  # report them all, then fail
            failed.append("%s: %s: %s" % (info.name, type(exc).__name__, exc))
print("imported %d modules under Python %s" % (count - len(failed), sys.version.split()[0]))
for line in failed:
    print("IMPORT FAILED " + line)
sys.exit(1 if failed else 0)
