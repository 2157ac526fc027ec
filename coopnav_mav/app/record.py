"""The live run's record, kept in parts so that a long flight holds arrays, not objects.

A :class:`~coopnav_mav.core.runrecord.RecordBuilder` keeps every event and output it is
given until it builds (each GNSS epoch with its arrays, each solution...: some 20 MB an
hour of flight).  :class:`RollingRecord` builds a part every :data:`CHUNK_EPOCHS` solutions
(the per-epoch arrays of a :class:`RunRecord`, a few hundred bytes an epoch) and starts a
new builder in the same local frame, joining the parts every :data:`MERGE_PARTS`;
:meth:`RollingRecord.build` joins the parts
(:func:`~coopnav_mav.core.runrecord.concat_records`).  The parts are cut between epochs,
after each epoch's outputs, so every join the builder makes (truth, UGV state, range,
planner status and command to their epoch) stays inside one part."""

from __future__ import annotations

from coopnav_mav.core.runrecord import RecordBuilder, RunRecord, concat_records
from coopnav_mav.core.types import NavSolution

CHUNK_EPOCHS = 60
MERGE_PARTS = 16  # then the parts are joined into one (fewer, larger arrays)


class RollingRecord:
    """``add`` every event and output as a RecordBuilder takes them; ``epoch_done`` after
    each epoch's outputs; ``build`` any time."""

    def __init__(self, chunk_epochs: int = CHUNK_EPOCHS, merge_parts: int = MERGE_PARTS):
        self.chunk_epochs = int(chunk_epochs)
        self.merge_parts = int(merge_parts)
        self._builder = RecordBuilder()
        self._parts: list[RunRecord] = []
        self._frame = None
        self._n = 0

    def add(self, item) -> None:
        self._builder.add(item)
        if type(item) is NavSolution:
            self._n += 1

    def epoch_done(self) -> None:
        if self._n < self.chunk_epochs:
            return
        part = self._builder.build()
        self._parts.append(part)
        if self._frame is None:
            self._frame = part.frame  # every later part in the first one's frame
        if len(self._parts) >= self.merge_parts:
            self._parts = [concat_records(self._parts)]
        self._builder = RecordBuilder(self._frame)
        self._n = 0

    @property
    def parts(self) -> int:
        """Parts held now (after merges)."""
        return len(self._parts)

    def build(self) -> RunRecord:
        return concat_records([*self._parts, self._builder.build()])
