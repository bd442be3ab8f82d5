"""The words for actions, objects and places, as data: a YAML file a user with their own robot can extend.

`DEFAULT_VOCABULARY` is the simulated home's (home_vocabulary.yaml, installed with this package). `load_vocabulary`
reads a user file on top of it: an object or place named there replaces the default entry of that name (or adds a
new one), and an action's list of verb forms and the list of negations are extended.

Objects and places have `phrases` (the caption grammar of robocap_sim writes them) and `also` (paraphrases that
people use and the parser reads, never written by the grammar, so that adding one does not change a dataset).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import yaml

from robocap_data.domain import ActionKind
from robocap_data.language.tokens import normalize_caption

HOME_VOCABULARY: Final[Path] = Path(__file__).with_name("home_vocabulary.yaml")


class VocabularyError(ValueError):
    """A vocabulary file that cannot be used; the message names the file and the entry."""


@dataclass(frozen=True)
class PlaceWords:
    phrases: tuple[str, ...]
    """Precise noun phrases; the first is the canonical one."""
    vague: tuple[str, ...] = ()
    """Less precise names (the room for a surface)."""
    also: tuple[str, ...] = ()
    """Paraphrases the parser reads and the grammar never writes."""


@dataclass(frozen=True, eq=False)
class Vocabulary:
    """Verb forms per action, noun phrases per object and place (compared and hashed by identity)."""

    actions: Mapping[ActionKind, tuple[str, ...]]
    objects: Mapping[str, tuple[str, ...]]
    places: Mapping[str, PlaceWords]
    source: tuple[str, ...] = field(default=())
    """The files it was read from."""
    object_also: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    """Per object: paraphrases the parser reads and the grammar never writes ("plush dog")."""
    negations: tuple[str, ...] = ()
    """Words and phrases that negate a caption ("not", "didn't"): such a caption is graded wrong."""

    def object_phrases(self, name: str) -> tuple[str, ...]:
        """Noun phrases of object `name` (canonical first); VocabularyError if unknown."""
        try:
            return self.objects[name]
        except KeyError:
            raise VocabularyError(f"unknown object {name!r}; the vocabulary has {sorted(self.objects)}") from None

    def place_words(self, name: str) -> PlaceWords:
        try:
            return self.places[name]
        except KeyError:
            raise VocabularyError(f"unknown place {name!r}; the vocabulary has {sorted(self.places)}") from None

    def merged(self, data: Mapping[str, Any], where: str) -> Vocabulary:
        """This vocabulary with the entries of a parsed vocabulary file on top (see the module docstring)."""
        unknown = sorted(set(data) - {"actions", "objects", "places", "negations"})
        if unknown:
            raise VocabularyError(f"{where}: unknown sections {unknown}; expected actions, objects, places, "
                                  f"negations")
        actions = dict(self.actions)
        for kind_name, forms in _mapping(data.get("actions", {}), f"{where}: actions").items():
            try:
                kind = ActionKind(kind_name)
            except ValueError:
                raise VocabularyError(f"{where}: actions.{kind_name}: not an action; expected one of "
                                      f"{[k.value for k in ActionKind]}") from None
            actions[kind] = tuple(dict.fromkeys(actions.get(kind, ()) + _phrases(forms, f"{where}: actions.{kind}")))
        objects = dict(self.objects)
        object_also = dict(self.object_also)
        for name, entry in _mapping(data.get("objects", {}), f"{where}: objects").items():
            if isinstance(entry, list):
                entry = {"phrases": entry}
            entry = _mapping(entry, f"{where}: objects.{name}")
            extra = sorted(set(entry) - {"phrases", "also"})
            if extra:
                raise VocabularyError(f"{where}: objects.{name}: unknown keys {extra}; expected phrases, also")
            objects[name] = _phrases(entry.get("phrases"), f"{where}: objects.{name}")
            object_also[name] = _phrases(entry.get("also", []), f"{where}: objects.{name}.also", empty=True)
        places = dict(self.places)
        for name, entry in _mapping(data.get("places", {}), f"{where}: places").items():
            entry = _mapping(entry, f"{where}: places.{name}")
            extra = sorted(set(entry) - {"phrases", "vague", "also"})
            if extra:
                raise VocabularyError(f"{where}: places.{name}: unknown keys {extra}; expected phrases, vague, also")
            places[name] = PlaceWords(_phrases(entry.get("phrases"), f"{where}: places.{name}.phrases"),
                                      _phrases(entry.get("vague", []), f"{where}: places.{name}.vague", empty=True),
                                      _phrases(entry.get("also", []), f"{where}: places.{name}.also", empty=True))
        negations = tuple(dict.fromkeys(
            self.negations + _phrases(data.get("negations", []), f"{where}: negations", empty=True)))
        return Vocabulary(actions, objects, places, (*self.source, where), object_also, negations)


def _mapping(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
        raise VocabularyError(f"{where}: expected a mapping of names, got {type(value).__name__}")
    return value


def _phrases(value: Any, where: str, empty: bool = False) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) and normalize_caption(v) for v in value):
        raise VocabularyError(f"{where}: expected a list of phrases (words), got {value!r:.80}")
    if not value and not empty:
        raise VocabularyError(f"{where}: needs at least one phrase")
    return tuple(" ".join(normalize_caption(v)) for v in value)


def _read(path: Path) -> Mapping[str, Any]:
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise VocabularyError(f"{path}: cannot be read ({exc.strerror})") from None
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise VocabularyError(f"{path}: not a YAML vocabulary ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise VocabularyError(f"{path}: expected a mapping with actions, objects, places")
    return data


@functools.cache
def _default() -> Vocabulary:
    return Vocabulary({}, {}, {}).merged(_read(HOME_VOCABULARY), str(HOME_VOCABULARY))


def load_vocabulary(path: str | os.PathLike[str] | None = None) -> Vocabulary:
    """The default (simulated home's) vocabulary, extended by the file at `path` if given."""
    base = _default()
    return base if path is None else base.merged(_read(Path(path)), str(path))


DEFAULT_VOCABULARY: Final[Vocabulary] = _default()
