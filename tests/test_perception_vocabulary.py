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
