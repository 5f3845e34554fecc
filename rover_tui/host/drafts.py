"""The operator's mission text on disk: the missions folder and the crash-safe draft.

This module owns every byte the Mission screen reads or writes, so the screen itself does
no file I/O and the rules below are tested without a UI:

- :class:`YamlFolder` lists ``missions/*.yaml`` (and ``sites/*.yaml``), checks a file
  name an operator typed, reads a file and writes the editor's text *exactly* (no
  newline translation, no re-dumping), either refusing to replace an existing file or
  replacing it atomically.
- :class:`DraftStore` keeps one autosaved copy of the editor buffer (and which mission
  file it came from) so that nothing typed is lost when the app or the laptop crashes.
  Writes go to a temporary file that is fsynced and then renamed over the old draft, so
  a crash in the middle of an autosave leaves the previous draft intact.

It is pure file I/O: no UI, no clock (the draft's age is its file's modification time),
no YAML parsing (a draft is whatever text was in the editor, valid or not).
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

from rover_tui.errors import Issue, RoverError

__all__ = [
    "DRAFT_NAME",
    "MISSION_SUFFIXES",
    "Draft",
    "DraftStore",
    "MissionFileError",
    "YamlFolder",
]

MISSION_SUFFIXES = (".yaml", ".yml")
DRAFT_NAME = "mission-draft.yaml"
_SOURCE_NAME = "mission-draft.source"  # the path the draft was edited from, one line
_MAX_NAME_CHARS = 100


class MissionFileError(RoverError):
    """A mission (or site) file or the draft could not be read or written; ``issue``
    names the file and why."""

    def __init__(self, issue: Issue) -> None:
        self.issue = issue
        super().__init__(str(issue))


def _write_atomically(path: Path, data: bytes) -> None:
    """Replace ``path`` by ``data`` all at once: a crash leaves the old or the new file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())  # the rename must not reach the disk before the bytes
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class YamlFolder:
    """A folder of YAML files the operator opens and saves (``missions/``, ``sites/``)."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)

    def list(self) -> list[Path]:
        """YAML files (``*.yaml``, ``*.yml``) in the folder, sorted by name; [] if none."""
        if not self.folder.is_dir():
            return []
        return sorted(
            (p for p in self.folder.iterdir() if p.suffix in MISSION_SUFFIXES and p.is_file()),
            key=lambda p: p.name,
        )

    @staticmethod
    def name_problem(name: str) -> str | None:
        """Why ``name`` cannot be a mission file name here, or None when it can."""
        stripped = name.strip()
        if not stripped:
            return "enter a file name, e.g. my-mission.yaml"
        if "/" in stripped or "\\" in stripped:
            return "a file name only: missions are saved in the missions folder"
        if stripped.startswith("."):
            return "the name must not start with '.' (hidden files are not listed)"
        if len(stripped) > _MAX_NAME_CHARS:
            return f"{len(stripped)} characters is more than the {_MAX_NAME_CHARS} allowed"
        if not stripped.isprintable():
            return "only printable characters are allowed"
        return None

    def path_for(self, name: str) -> Path:
        """The file for ``name`` in this folder (``.yaml`` added when missing).

        Raises :class:`MissionFileError` when :meth:`name_problem` finds a problem.
        """
        problem = self.name_problem(name)
        if problem is not None:
            raise MissionFileError(Issue(problem, file=name, field="name"))
        stripped = name.strip()
        if not stripped.endswith(MISSION_SUFFIXES):
            stripped += MISSION_SUFFIXES[0]
        return self.folder / stripped

    @staticmethod
    def read(path: Path) -> str:
        """The text of a mission file (UTF-8, newlines as written)."""
        try:
            return Path(path).read_bytes().decode("utf-8")
        except OSError as exc:
            reason = exc.strerror or str(exc)
            raise MissionFileError(
                Issue(f"cannot read the file: {reason}", file=str(path))
            ) from exc
        except UnicodeDecodeError as exc:
            raise MissionFileError(
                Issue(f"not UTF-8 text (byte {exc.start}): not a mission file", file=str(path))
            ) from exc

    @staticmethod
    def write(path: Path, text: str, *, overwrite: bool) -> None:
        """Write ``text`` to ``path`` byte for byte (UTF-8).

        With ``overwrite=False`` an existing file is never touched (the check and the
        creation are one system call, so there is no race); with ``overwrite=True`` the
        old file is replaced atomically.
        """
        p = Path(path)
        data = text.encode("utf-8")
        try:
            if overwrite:
                _write_atomically(p, data)
                return
            p.parent.mkdir(parents=True, exist_ok=True)
            with open(p, "xb") as f:
                f.write(data)
        except FileExistsError as exc:
            raise MissionFileError(
                Issue("the file already exists; confirm to overwrite it", file=str(p))
            ) from exc
        except OSError as exc:
            reason = exc.strerror or str(exc)
            raise MissionFileError(Issue(f"cannot write the file: {reason}", file=str(p))) from exc


@dataclass(frozen=True, slots=True)
class Draft:
    """An autosaved editor buffer."""

    text: str
    source: Path | None
    """The mission file the text was edited from; None for a mission never saved."""
    saved_at_s: float
    """Modification time of the draft file (``os.stat`` seconds, wall clock)."""

    def newer_than_source(self) -> bool:
        """True unless the source file was written after the draft (then it is stale)."""
        if self.source is None:
            return True
        try:
            return self.saved_at_s >= self.source.stat().st_mtime
        except OSError:
            return True  # the source is gone: the draft is all that is left


class DraftStore:
    """One autosaved copy of the Mission screen's editor buffer in ``folder``."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)

    @property
    def path(self) -> Path:
        """The draft file itself (plain YAML text: an operator can also open it by hand)."""
        return self.folder / DRAFT_NAME

    def save(self, text: str, source: Path | None = None) -> None:
        """Store ``text`` (exactly) as the draft, remembering the file it belongs to."""
        try:
            _write_atomically(
                self.folder / _SOURCE_NAME,
                (str(source) if source is not None else "").encode("utf-8"),
            )
            _write_atomically(self.path, text.encode("utf-8"))
        except OSError as exc:
            reason = exc.strerror or str(exc)
            raise MissionFileError(
                Issue(f"cannot autosave the draft: {reason}", file=str(self.path))
            ) from exc

    def load(self) -> str | None:
        """The draft text, or None when there is no (readable) draft."""
        draft = self.load_draft()
        return None if draft is None else draft.text

    def load_draft(self) -> Draft | None:
        """The draft with its source file and age, or None when there is none."""
        try:
            data = self.path.read_bytes()
            saved_at_s = self.path.stat().st_mtime
        except OSError:
            return None
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            return None  # not written by save(); nothing of the operator's to restore
        try:
            source_text = (self.folder / _SOURCE_NAME).read_text(encoding="utf-8").strip()
        except (OSError, UnicodeDecodeError):
            source_text = ""
        return Draft(text, Path(source_text) if source_text else None, saved_at_s)

    def clear(self) -> None:
        """Forget the draft (after a save, or when the operator discards it)."""
        for name in (DRAFT_NAME, _SOURCE_NAME):
            try:
                (self.folder / name).unlink(missing_ok=True)
            except OSError as exc:
                reason = exc.strerror or str(exc)
                raise MissionFileError(
                    Issue(f"cannot remove the draft: {reason}", file=str(self.folder / name))
                ) from exc
