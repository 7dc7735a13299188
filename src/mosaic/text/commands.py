"""Fetch-object commands (levels L1-L5) and the original MOSAIC command-file format."""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from mosaic.catalog import Catalog, get_fold, n_folds
from mosaic.io import DocumentError, read_yaml, write_text
from mosaic.text.descriptions import article, stable_seed

VERBS = ("fetch", "bring", "get")
LEVELS = (1, 2, 3, 4, 5)
COMMANDS_PER_FOLD = 20


class CommandError(ValueError):
    """Commands cannot be generated (no valid target/distractor) or a command file is malformed."""


@dataclass
class Command:
    """One fetch command: the target and the distractors it must be told apart from."""

    target: str
    query: str
    distractors: list[str]
    distractor_queries: list[str] = field(default_factory=list)
    sound_behavior: str | None = None

    @property
    def candidates(self) -> list[str]:
        return [self.target, *self.distractors]

    def to_original(self) -> dict:
        queries = self.distractor_queries or [""] * len(self.distractors)
        return {
            "target_object_name": self.target,
            "target_query": self.query,
            "target_sound_behavior": self.sound_behavior,
            "distractor_objects": [
                {"distractor_object": d, "distractor_object_query": q}
                for d, q in zip(self.distractors, queries, strict=True)
            ],
        }

    @classmethod
    def from_original(cls, entry: dict) -> Command:
        """One entry of the original format, checked against its schema."""
        return _entry(Path("<entry>"), "command", 0, entry)


def _is_phrase(values: list[str]) -> str:
    return " and ".join(values)


def _object_query(verb: str, words: list[str]) -> str:
    return f"{verb} an object that is {_is_phrase(words)}"


def _say(catalog: Catalog, value: str, rng: random.Random) -> str:
    return rng.choice(catalog.synonyms_of(catalog.type_of(value), value))


def object_terms(catalog: Catalog, obj: str) -> frozenset[str]:
    """Every word that describes ``obj``: its property values and all their synonyms."""
    info = catalog.get(obj)
    return frozenset(w for t, vals in info.properties.items() for v in vals for w in catalog.synonyms_of(t, v))


def _fits(catalog: Catalog, obj: str, words: list[str]) -> bool:
    """Whether ``obj`` is described by every one of ``words`` (so it would answer the query too)."""
    terms = object_terms(catalog, obj)
    return all(w in terms for w in words)


def _describe_distractor(catalog: Catalog, d: str, target: str, verb: str, rng: random.Random) -> str:
    """A query that fits the distractor: one of its values the target lacks (else any of its
    values)."""
    own = sorted(catalog.get(d).values)
    if not own:
        cat = catalog.category_phrase(catalog.category_of(d))
        return f"{verb} {article(cat)} {cat}"
    pool = [v for v in own if not catalog.get(target).has(v)] or own
    return _object_query(verb, [rng.choice(pool)])


def _draw(level: int, test: list[str], catalog: Catalog, rng: random.Random, prop_type: str | None):
    """One command at ``level`` or None when the random draw has no valid distractor."""
    verb = rng.choice(VERBS)
    target = rng.choice(test)
    info = catalog.get(target)
    others = [o for o in test if catalog.category_of(o) != info.category]
    if level == 1:
        cat = info.category
        phrase = rng.choice(catalog.category_words(cat))
        ds = rng.sample(others, 1)
        qs = [f"{verb} {article(catalog.category_phrase(catalog.category_of(d)))} "
              f"{catalog.category_phrase(catalog.category_of(d))}" for d in ds]
        return Command(target, f"{verb} {article(phrase)} {phrase}", ds, qs)
    if level in (2, 5):
        if level == 5:
            values = list(info.properties.get(prop_type, ()))
        else:
            values = sorted(info.values)
        if not values:
            return None
        p = rng.choice(values)
        pool = [o for o in others if not catalog.get(o).has(p)]
        if level == 5:
            pool = [o for o in pool if catalog.get(o).properties.get(prop_type)]
        if not pool:
            return None
        ds = rng.sample(pool, 1)
        words = [_say(catalog, p, rng)]
    else:
        values = sorted(info.values)
        if len(values) < 2:
            return None
        p1, p2 = rng.sample(values, 2)
        pool = [o for o in others if catalog.get(o).has(p1) + catalog.get(o).has(p2) <= 1]
        n_d = 1 if level == 3 else 2
        if len(pool) < n_d:
            return None
        ds = rng.sample(pool, n_d)
        words = [_say(catalog, p1, rng), _say(catalog, p2, rng)]
    # a synonym may name a value of another object too ("hard": Weight/heavy and the Hardness value
    # hard, "cushy": soft and squishy): a query a distractor also answers, or that says one word
    # twice, is redrawn
    if len(set(words)) < len(words) or any(_fits(catalog, d, words) for d in ds):
        return None
    query = _object_query(verb, words)
    return Command(target, query, ds, [_describe_distractor(catalog, d, target, verb, rng) for d in ds])


def generate_commands(
    level: int,
    fold: int,
    n: int = COMMANDS_PER_FOLD,
    seed: int = 0,
    prop_type: str | None = None,
    *,
    catalog: Catalog,
    max_tries: int = 5000,
) -> list[Command]:
    """``n`` distinct commands of ``level`` over the test objects of the catalog's ``fold`` (L5
    needs ``prop_type``, one of the catalog's property types)."""
    if level not in LEVELS:
        raise CommandError(f"level must be one of {LEVELS}, got {level}")
    if level == 5 and prop_type not in catalog.property_types:
        raise CommandError(f"level 5 needs a property type, one of {', '.join(catalog.property_types)}")
    if level != 5:
        prop_type = None  # only L5 uses it: L1-L4 commands must not change with it
    test = list(get_fold(fold, catalog).test)
    rng = random.Random(stable_seed("commands", seed, level, fold, prop_type))
    out: dict[tuple, Command] = {}
    for _ in range(max_tries):
        if len(out) == n:
            break
        cmd = _draw(level, test, catalog, rng, prop_type)
        if cmd is not None:
            out.setdefault((cmd.target, cmd.query, tuple(cmd.distractors)), cmd)
    if len(out) < n:
        raise CommandError(
            f"only {len(out)} distinct valid L{level}{'/' + prop_type if prop_type else ''} commands "
            f"exist for fold {fold} (asked for {n}): {_why_few(level, test, catalog, prop_type)}"
        )
    return list(out.values())


def _why_few(level: int, test: list[str], catalog: Catalog, prop_type: str | None) -> str:
    """Why a fold's test objects allow few distinct commands (each needs a distractor that differs
    from it)."""
    cats = len({catalog.category_of(o) for o in test})
    if level == 5:
        values = {v for o in test for v in catalog.get(o).properties.get(prop_type, ())}
        return (f"its {len(test)} test objects hold {len(values)} distinct {prop_type} value(s) "
                f"({', '.join(sorted(values)) or 'none'}); a command needs a distractor without the target's")
    return f"its {len(test)} test objects are of {cats} categories; a distractor must be of another category"


def generate_command_set(
    level: int, seed: int = 0, prop_type: str | None = None, n: int = COMMANDS_PER_FOLD,
    folds: list[int] | None = None, *, catalog: Catalog,
) -> dict[int, list[Command]]:
    """``generate_commands`` for each of ``folds`` (default: every fold of the catalog)."""
    return {k: generate_commands(level, k, n, seed, prop_type, catalog=catalog)
            for k in (folds or range(n_folds(catalog)))}


def level_name(level: int, prop_type: str | None = None) -> str:
    return f"L{level}/{prop_type}" if level == 5 else f"L{level}"


def save_commands(path: str | Path, commands: dict[int, list[Command]]) -> None:
    """Write the original MOSAIC format: ``fold_k`` -> list of command entries."""
    doc = {f"fold_{k}": [c.to_original() for c in cmds] for k, cmds in sorted(commands.items())}
    write_text(path, yaml.safe_dump(doc, sort_keys=False, allow_unicode=True))


#: a command file of 5 folds x 20 commands x a few fields is a few kB; these bounds leave room for
#: far larger ones
MAX_COMMAND_FILE_BYTES = 8 << 20
MAX_COMMAND_NODES = 1_000_000
_TEXT_FIELDS = ("target_object_name", "target_query")


def _entry(path: Path, key: str, i: int, entry) -> Command:
    """One command entry checked against the schema: every name and query a string, distractors a
    list."""
    where = f"{path}: {key}[{i}]"
    if not isinstance(entry, dict):
        raise CommandError(f"{where}: expected a mapping, got {type(entry).__name__}")
    for f in _TEXT_FIELDS:
        if not isinstance(entry.get(f), str) or not entry[f].strip():
            raise CommandError(f"{where}: {f} must be a non-empty string, got {type(entry.get(f)).__name__}")
    sound = entry.get("target_sound_behavior")
    if sound is not None and not isinstance(sound, str):
        raise CommandError(f"{where}: target_sound_behavior must be a string, got {type(sound).__name__}")
    ds = entry.get("distractor_objects")
    if not isinstance(ds, list) or not ds:
        raise CommandError(f"{where}: distractor_objects must be a non-empty list (a command needs a distractor)")
    names, queries = [], []
    for j, d in enumerate(ds):
        q = d.get("distractor_object_query", "") if isinstance(d, dict) else None
        if not isinstance(d, dict) or not isinstance(d.get("distractor_object"), str) or not isinstance(q or "", str):
            raise CommandError(f"{where}: distractor_objects[{j}] must map distractor_object (and "
                               "distractor_object_query) to strings")
        names.append(d["distractor_object"])
        queries.append(q or "")
    target = entry["target_object_name"]
    if target in names:
        raise CommandError(f"{where}: the target {target!r} is listed as its own distractor")
    if len(set(names)) != len(names):
        raise CommandError(f"{where}: a distractor is listed twice: {names}")
    return Command(target, entry["target_query"], names, queries, sound)


def load_commands(path: str | Path, catalog: Catalog) -> dict[int, list[Command]]:
    """Read an original-format command file over the catalog's objects and folds; unknown objects,
    malformed entries and files that are not the command schema (too large, alias bombs, non-string
    fields, duplicate keys) are errors."""
    folds = n_folds(catalog)
    path = Path(path)
    if not folds:
        raise CommandError(f"{path}: the {catalog.name} dataset has no folds to read commands for")
    try:  # bounded: refused before any value is constructed (mosaic.io.read_yaml)
        doc = read_yaml(path, MAX_COMMAND_FILE_BYTES, MAX_COMMAND_NODES)
    except OSError as e:
        raise CommandError(f"cannot read command file {path}: {e}") from e
    except DocumentError as e:
        raise CommandError(f"{e} (not a command file)" if "refused" in e.reason else
                           f"cannot read command file {e}") from e
    if not isinstance(doc, dict):
        raise CommandError(f"{path}: expected a mapping fold_0..fold_{folds - 1} -> commands")
    out: dict[int, list[Command]] = {}
    for key, entries in doc.items():
        if not (isinstance(key, str) and key.startswith("fold_") and key[5:].isdigit()):
            raise CommandError(f"{path}: unexpected key {str(key)[:40]!r} (expected fold_<k>)")
        if int(key[5:]) >= folds:
            raise CommandError(f"{path}: {key}: there are only folds 0..{folds - 1}")
        if entries is not None and not isinstance(entries, list):
            raise CommandError(f"{path}: {key} must be a list of commands, got {type(entries).__name__}")
        cmds = [_entry(path, key, i, e) for i, e in enumerate(entries or [])]
        for c in cmds:
            for o in c.candidates:
                if o not in catalog.objects:
                    raise CommandError(f"{path}: {key}: unknown object {o[:60]!r}")
        out[int(key[5:])] = cmds
    return out


def generate_for_objects(commands_dir: Path, objects: list[str], seed: int = 0, n: int = 20, *,
                         catalog: Catalog) -> tuple[dict[str, dict[int, list[Command]]], list[str]]:
    """L1-L4 and L5 per property type over ``objects``, generated once into ``commands_dir`` (one
    YAML per level) and read back; ``(command sets by level name, notes)``.

    With fewer objects than the catalog's (e.g. a synthetic subset), a level that has fewer than
    ``n`` distinct valid commands per fold gets as many as exist, and one with none is skipped; both
    are named in the notes. """
    full = catalog
    catalog = full if len(objects) == len(full.names) else full.subset(objects)
    out, notes = {}, []
    for level, ptype in [(lv, None) for lv in (1, 2, 3, 4)] + [(5, t) for t in full.l5_types]:
        name = level_name(level, ptype)
        path = Path(commands_dir) / f"{name.replace('/', '_')}.yaml"
        if not path.exists():
            k, why = n, ""
            while k >= 1:
                try:
                    save_commands(path, generate_command_set(level, seed, ptype, k, catalog=catalog))
                    break
                except CommandError as e:
                    k, why = k // 2, str(e).rpartition("): ")[2]
            if k < 1:
                notes.append(f"{name} skipped ({why})")
                continue
            if k < n:
                notes.append(f"{name} {k} per fold")
        out[name] = load_commands(path, full)
    return out, notes


# ---- wordings: the original MOSAIC form and paraphrases of it
# ---------------------------------------------------
#: Command wordings: the original form ("fetch an object that is heavy") and paraphrases of it.
WORDINGS = ("original", "paraphrase")
#: Paraphrases of "<verb> an object that is <p>" (<p>: "heavy" or "heavy and soft").
PARAPHRASE_OBJECT = ("I need something {p}", "hand me the {p} one", "which of these is {p}? bring it",
                     "could you pass me something {p}", "find me the {p} thing")
#: Paraphrases of "<verb> a <category>" (L1).
PARAPHRASE_CATEGORY = ("I need {a} {c}", "hand me the {c}", "which of these is {a} {c}? bring it",
                       "could you pass me the {c}", "find me {a} {c}")
_OBJECT_HEAD = " an object that is "


def paraphrase(cmd: Command, seed: int = 0) -> Command:
    """The same command (target, distractors) with its query reworded by one of the paraphrase
    templates.

    Queries of another form than the generated ones ("<verb> an object that is ...", "<verb> a
    <category>") are kept as they are. """
    rng = random.Random(stable_seed("paraphrase", seed, cmd.target, cmd.query, *cmd.distractors))
    verb, _, rest = cmd.query.partition(" ")
    if cmd.query.startswith(verb + _OBJECT_HEAD):
        query = rng.choice(PARAPHRASE_OBJECT).format(p=cmd.query[len(verb + _OBJECT_HEAD):])
    elif verb in VERBS and rest.split(" ", 1)[0] in ("a", "an") and " " in rest:
        a, _, c = rest.partition(" ")
        query = rng.choice(PARAPHRASE_CATEGORY).format(a=a, c=c)
    else:
        query = cmd.query
    return Command(cmd.target, query, list(cmd.distractors), list(cmd.distractor_queries), cmd.sound_behavior)


def reword(commands: dict[int, list[Command]], wording: str, seed: int = 0) -> dict[int, list[Command]]:
    """``commands`` in ``wording`` (one of ``WORDINGS``); targets and distractors are unchanged."""
    if wording not in WORDINGS:
        raise CommandError(f"unknown wording {wording!r}; known: {', '.join(WORDINGS)}")
    if wording == "original":
        return commands
    return {k: [paraphrase(c, seed) for c in cmds] for k, cmds in commands.items()}


def generic_commands() -> list[str]:
    """Commands that name no object, category or property, in every wording: their mean embedding is
    the command side's centring mean (fixed: it depends on no test object and no test command)."""
    out = [f"{v} an object" for v in VERBS] + [f"{v} an object that is" for v in VERBS] + [f"{v} it" for v in VERBS]
    out += [" ".join(t.format(p="", a="", c="").split()) for t in PARAPHRASE_OBJECT + PARAPHRASE_CATEGORY]
    return out
