"""Word vocabulary: deterministic ids, specials, encode/decode, JSON form."""

import json

import pytest

from robocap_captioner.vocabulary import BOS_ID, EOS_ID, PAD_ID, SPECIAL_TOKENS, UNK_ID, WordVocabulary


def test_build_orders_by_frequency_then_alphabet_after_the_specials() -> None:
    vocab = WordVocabulary.build([["bring", "the", "cup"], ["drop", "the", "apple"], ["bring", "it"]])
    assert vocab.words[:4] == SPECIAL_TOKENS == ("<pad>", "<bos>", "<eos>", "<unk>")
    assert (PAD_ID, BOS_ID, EOS_ID, UNK_ID) == (0, 1, 2, 3)
    assert vocab.words[4:] == ("bring", "the", "apple", "cup", "drop", "it")
    assert len(WordVocabulary.build([["a", "b", "a"]], min_count=2)) == 5


def test_encode_decode() -> None:
    vocab = WordVocabulary.build([["bring", "the", "cup"]])
    ids = vocab.encode(["bring", "the", "mug"])
    assert ids == [4, 6, UNK_ID]  # all counts 1: bring=4, cup=5, the=6
    assert vocab.decode([BOS_ID, *ids, EOS_ID, 4, PAD_ID]) == ["bring", "the", "<unk>"]
    with pytest.raises(ValueError, match="string"):
        vocab.encode("bring the cup")  # type: ignore[arg-type]
    with pytest.raises(IndexError):
        vocab.decode([99])


def test_json_round_trip_and_validation() -> None:
    vocab = WordVocabulary.build([["bring", "the", "cup"]])
    again = WordVocabulary.from_dict(json.loads(json.dumps(vocab.to_dict())))
    assert again == vocab and hash(again) == hash(vocab)
    with pytest.raises(ValueError, match="format"):
        WordVocabulary.from_dict({"words": list(vocab.words)})
    with pytest.raises(ValueError, match="must start with"):
        WordVocabulary(["a", "b"])
    with pytest.raises(ValueError, match=r"words\[5\].*duplicated"):
        WordVocabulary([*SPECIAL_TOKENS, "cup", "cup"])
    with pytest.raises(ValueError, match=r"words\[4\]"):
        WordVocabulary([*SPECIAL_TOKENS, "two words"])
    with pytest.raises(ValueError, match=r"captions\[0\].*reserved"):
        WordVocabulary.build([["<eos>"]])
