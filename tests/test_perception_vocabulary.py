"""Instructions -> detector labels, unknown objects, and the shipped label embeddings."""
from __future__ import annotations

import numpy as np
import pytest

from runtime.perception.vocabulary import (SYNONYMS, UnknownObjectError, Vocabulary,
                                           read_embeddings)


@pytest.fixture(scope="module")
def vocab():
    return Vocabulary.load()


PHRASINGS = [
    ("find the telly", "tv"),
    ("go to the TV", "tv"),
    ("Go to the television, please.", "tv"),
    ("where is my rucksack", "backpack"),
    ("where's my bag?", "backpack"),
    ("find my back pack", "backpack"),
    ("find the backpacks", "backpack"),
    ("navigate to the sofa", "couch"),
    ("look for the fridge", "refrigerator"),
    ("kick the ball", "sports ball"),
    ("find the football", "sports ball"),
    ("water the plant", "potted plant"),
    ("where are the potted plants", "potted plant"),
    ("go to the kitchen table", "dining table"),
    ("go to the table", "dining table"),
    ("find the remote on the couch", "remote"),
    ("the tv remote", "remote"),
    ("find my mobile phone", "cell phone"),
    ("where did I leave my phone", "cell phone"),
    ("bring me a mug", "cup"),
    ("find the hair dryer", "hair drier"),
    ("go to the loo", "toilet"),
    ("find the teddy", "teddy bear"),
    ("find the person", "person"),
    ("find the people", "person"),
    ("show me the mice", "mouse"),
    ("find the microwave oven", "microwave"),
    ("FIND THE CHAIR!!!", "chair"),
    # typos
    ("find the telivision", "tv"),
    ("where is my backpak", "backpack"),
    ("go to the chiar", "chair"),
    ("find the refridgerator", "refrigerator"),
    ("find the laptpo", "laptop"),
]


@pytest.mark.parametrize("text,label", PHRASINGS)
def test_phrasings_resolve_to_labels(vocab, text, label):
    assert vocab.resolve(text) == label


@pytest.mark.parametrize("text,close", [
    ("find the unicorn", None),
    ("find my keys", "keyboard"),
    ("go to the spoonzilla", "spoon"),
    ("find the", None),
])
def test_unknown_objects_are_rejected_with_suggestions(vocab, text, close):
    with pytest.raises(UnknownObjectError) as err:
        vocab.resolve(text)
    msg = str(err.value)
    assert "unknown object" in msg and repr(text) in msg
    assert isinstance(err.value, ValueError)
    if close is not None:
        assert close in err.value.candidates and close in msg
    if not err.value.candidates:
        assert "the detector knows: person, bicycle" in msg  # nothing close: list them all


def test_room_words_are_not_objects(vocab):
    with pytest.raises(UnknownObjectError):
        vocab.resolve("go to the kitchen")
    assert vocab.resolve("find the cup in the kitchen") == "cup"


def test_synonyms_point_at_real_labels(vocab):
    assert all(label in vocab for label in SYNONYMS.values())
    assert "tv" in vocab and "telly" not in vocab


def test_custom_label_set_drops_foreign_synonyms():
    v = Vocabulary(["tv", "box"])
    assert v.resolve("find the telly") == "tv"
    with pytest.raises(UnknownObjectError):
        v.resolve("find the sofa")  # couch is not a label of this model


def test_embeddings_are_unit_and_semantic(vocab):
    assert vocab.has_embeddings
    e = vocab.embedding("tv")
    assert e.shape == (384,) and e.dtype == np.float32
    assert np.linalg.norm(e) == pytest.approx(1.0, abs=1e-5)
    assert vocab.similarity("tv", "tv") == pytest.approx(1.0, abs=1e-5)
    assert vocab.similarity("tv", "couch") == pytest.approx(vocab.similarity("couch", "tv"))
    # related household pairs above unrelated ones
    assert vocab.similarity("tv", "remote") > vocab.similarity("tv", "giraffe")
    assert vocab.similarity("keyboard", "mouse") > vocab.similarity("keyboard", "broccoli")
    assert vocab.similarity("bed", "bedroom") > vocab.similarity("bed", "kitchen")
    assert vocab.similarity("refrigerator", "kitchen") > vocab.similarity("refrigerator",
                                                                          "bedroom")
    # a synonym shares its label's vector
    np.testing.assert_array_equal(vocab.embedding("telly"), vocab.embedding("tv"))


def test_similarity_to_free_text(vocab):
    assert vocab.similarity_to_text("the telly", "tv") == pytest.approx(1.0, abs=1e-5)
    q = "a mug in the kitchen"
    assert vocab.similarity_to_text(q, "cup") > vocab.similarity_to_text(q, "bed")
    assert vocab.similarity_to_text("something in the bedroom", "bed") > \
        vocab.similarity_to_text("something in the bedroom", "oven")
    with pytest.raises(UnknownObjectError, match="no text encoder"):
        vocab.similarity_to_text("something shiny", "tv")
    with pytest.raises(UnknownObjectError, match="no embedding"):
        vocab.embedding("unicorn")


def test_without_embeddings_lookup_still_works():
    v = Vocabulary.load(embeddings_path=None)
    assert v.resolve("find the telly") == "tv"
    with pytest.raises(ValueError, match="no embeddings loaded"):
        v.similarity("tv", "couch")


def test_bad_embeddings_files(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        Vocabulary.load(embeddings_path=str(tmp_path / "none.npz"))
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a label embeddings file"):
        read_embeddings(str(junk))
    wrong = tmp_path / "wrong.npz"
    np.savez(wrong, terms=np.array(["a", "b"]), vectors=np.ones((3, 4)))
    with pytest.raises(ValueError, match="finite 2 x D"):
        read_embeddings(str(wrong))
    zero = tmp_path / "zero.npz"
    np.savez(zero, terms=np.array(["a"]), vectors=np.zeros((1, 4)))
    with pytest.raises(ValueError, match="zero vectors"):
        read_embeddings(str(zero))


def test_shipped_embeddings_cover_every_label(vocab):
    with np.load(Vocabulary.load.__defaults__[1]) as data:
        assert data["vectors"].dtype == np.float16
        assert list(data["labels"]) == vocab.labels
        assert str(data["model"]) == "sentence-transformers/all-MiniLM-L6-v2"
    for label in vocab.labels:
        assert np.linalg.norm(vocab.embedding(label)) == pytest.approx(1.0, abs=1e-5)


def test_bad_text_types(vocab):
    with pytest.raises(TypeError, match="expected text"):
        vocab.resolve(None)


def test_from_settings(tmp_path):
    from runtime.config import Settings
    p = Settings().perception
    v = Vocabulary.from_settings(p)
    assert len(v.labels) == 80 and v.has_embeddings
    assert Vocabulary.from_settings(p, labels=["tv", "cup"]).labels == ["tv", "cup"]
    p.labels_path = str(tmp_path / "none.names")
    with pytest.raises(ValueError, match="perception.labels_path: cannot read"):
        Vocabulary.from_settings(p)


# --- hardening: provenance, long and random input ---------------------------------------

@pytest.mark.parametrize("text,label,how,described", [
    ("find the tv", "tv", "exact", "tv"),
    ("find the backpacks", "backpack", "exact", "backpack"),
    ("find my back pack", "backpack", "exact", "backpack"),
    ("where is my rucksack", "backpack", "synonym", "rucksack -> backpack"),
    ("find the telly", "tv", "synonym", "telly -> tv"),
    ("find the tablet", "dining table", "fuzzy", "tablet -> dining table (fuzzy)"),
    ("go to the chiar", "chair", "fuzzy", "chiar -> chair (fuzzy)"),
    ("find the potted plnat", "potted plant", "fuzzy", "potted plnat -> potted plant (fuzzy)"),
    ("find the pottd plnat", "potted plant", "fuzzy", "pottd plnat -> potted plant (fuzzy)"),
])
def test_the_result_says_how_the_label_was_read(vocab, text, label, how, described):
    got = vocab.resolve(text)
    assert got == label and isinstance(got, str) and hash(got) == hash(label)
    assert got.how == how and got.fuzzy == (how == "fuzzy")
    assert got.describe() == described
    import pickle
    again = pickle.loads(pickle.dumps(got))
    assert again == label and again.describe() == described


def test_random_letters_rarely_resolve_and_never_silently(vocab):
    """Random letter words: a fuzzy reading needs one edit in 5 to 9 letters and the first
    letter right, so at most 1 in 1000 random texts is read as an object (here 1 of
    3000: 'spoun' as spoon), and that reading is marked fuzzy for the user."""
    rng = np.random.default_rng(7)
    alphabet = np.array(list("bdfghjkmnpqrsuvxyz0123456789aeio"))
    fuzzy = []
    for _ in range(3000):
        words = ["".join(rng.choice(alphabet, rng.integers(4, 10)))
                 for _ in range(rng.integers(1, 5))]
        # resolve() reads the first of these (mentions() is its scan, without the
        # suggestions a failed resolve() computes)
        objects = [m for m in vocab.mentions(" ".join(words)) if m.label is not None]
        if objects and objects[0].fuzzy:
            fuzzy.append(objects[0])
        elif objects:  # exact: a real word by chance
            assert " ".join(words[objects[0].start:objects[0].end]) == objects[0].term
    assert len(fuzzy) <= 3, fuzzy
    text = "spoun dhuoz d544f"  # the one of them
    assert vocab.resolve(text).describe() == "spoun -> spoon (fuzzy)"


@pytest.mark.parametrize("text", ["bttl", "xbotxtlex", "btlle", "obttlex"])
def test_letters_near_bottle_are_not_a_bottle(vocab, text):
    with pytest.raises(UnknownObjectError):
        vocab.resolve("find the %s" % text)


def test_long_text_is_refused_briefly_before_any_matching(vocab):
    long_text = "find " + "qwzrtp " * 1500 + "backpack"  # 10 kB
    with pytest.raises(ValueError) as err:
        vocab.resolve(long_text)
    msg = str(err.value)
    assert "10513 characters long, at most 500" in msg and len(msg) < 200
    with pytest.raises(ValueError, match="at most 500"):
        vocab.mentions(long_text)


def test_errors_quote_the_text_briefly(vocab):
    text = "please go and find the " + "zqxv " * 90  # under the cap, no object
    with pytest.raises(UnknownObjectError) as err:
        vocab.resolve(text)
    msg = str(err.value)
    assert msg.count("zqxv") < 30 and len(msg) < 400, msg
    assert "characters)" in msg


def test_the_first_object_is_the_target_even_after_a_typo(vocab):
    assert vocab.resolve("find the telivision on the couch") == "tv"
    assert vocab.resolve("the couch near the telivision") == "couch"
