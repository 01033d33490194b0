"""rerun-sdk 0.41 internals collabviz relies on, in one place.

* ``line_strip_type``: the Arrow type of a batch of 2D line strips, so that
  hand–object links are built as one Arrow array (the SDK's own conversion
  walks the strips in Python: 76 ms for 40,000 links, this 2 ms).
* ``BlueprintSender``: ``RecordingStream.send_blueprint`` makes a new
  blueprint stream on every call, and in 0.41 each one leaves two threads and
  ~1 MB behind for good (a thousand tuning changes: 2,000 threads). One stream,
  drained by every send, keeps both flat; it makes the same calls as
  ``send_blueprint`` (``rerun_bindings``). It also sends only what changed: a
  layout's containers and views get ids from their place in the tree (the SDK
  draws a random id per object), and of the entities a layout logs into the
  blueprint store only those whose components differ from the ones sent before
  go out; an unchanged layout sends nothing. The viewer's gRPC server keeps
  every blueprint message for good (a full layout of the tuning session is
  ~200 KB: a thousand changes, 200 MB), and the blueprint store answers
  latest-at, so an entity not sent again keeps its value.

``tests/test_compat.py`` exercises both; an upgrade that removes what they
reach for fails there, and ``check_version`` names the release line.
"""

from __future__ import annotations

from . import CompatError

#: the rerun-sdk release line this module was written against (pyproject pins it)
RERUN_LINE = "0.41."


def check_version() -> None:
    import rerun as rr
    if not rr.__version__.startswith(RERUN_LINE):
        raise CompatError(f"collabviz/compat/rerun.py was written for rerun-sdk {RERUN_LINE}x, found "
                          f"{rr.__version__}: install the pinned version (pip install 'rerun-sdk=={RERUN_LINE}*')")


def line_strip_type():
    """The Arrow type of ``LineStrip2D`` components (a list of 2-float points)."""
    import rerun as rr
    check_version()
    return rr.components.LineStrip2DBatch._ARROW_DATATYPE


class BlueprintSender:
    """Sends one recording's successive blueprints through a single blueprint stream,
    the layouts at increasing ``blueprint`` times (the newest wins), each entity of
    the blueprint store only when it differs from what was sent before."""

    def __init__(self, rec, application_id: str):
        import rerun_bindings
        from rerun.recording_stream import RecordingStream
        check_version()
        self.rec, self._bindings = rec, rerun_bindings
        self.stream = RecordingStream._from_native(rerun_bindings.new_blueprint(
            application_id=application_id, make_default=False, make_thread_default=False, default_enabled=True))
        self.storage = self.stream.memory_recording()
        self.sent = 0              # layouts sent (an unchanged one is not)
        self.entities_sent = 0     # blueprint entities logged, over all layouts
        self._last: dict[tuple[str, bool], list] = {}   # (path, static) -> the components last sent there

    def send(self, layout) -> bool:
        """Send what ``layout`` changes in the viewer's blueprint; whether anything was."""
        blueprint = layout.to_blueprint()
        if hasattr(blueprint, "root_container"):
            _stable_ids(blueprint.root_container, "root")
        calls = _LoggedCalls()
        blueprint._log_to_stream(calls)
        changed = []
        for path, entities, static in calls.calls:
            batches = _batches(entities)
            if not _same(self._last.get((path, static)), batches):
                changed.append((path, entities, static, batches))
        if not changed:
            return False
        self.stream.set_time("blueprint", sequence=self.sent)
        for path, entities, static, _ in changed:
            self.stream.log(path, *entities, static=static)
        self._bindings.send_blueprint(self.storage.storage, True, True, recording=self.rec.to_native())
        for path, _, static, batches in changed:   # what the viewer has, once it was sent
            self._last[path, static] = batches
        self.sent += 1
        self.entities_sent += len(changed)
        return True


class _LoggedCalls:
    """Stands in for the blueprint stream while a layout logs itself (``_log_to_stream``
    calls only ``log``), so that the sender can compare before sending."""

    def __init__(self):
        self.calls: list[tuple[str, tuple, bool]] = []

    def log(self, path, *entities, static: bool = False) -> None:
        self.calls.append((str(path), entities, static))


def _stable_ids(node, place: str) -> None:
    """Give every container and view of a layout an id from its place in the tree
    (its parent's place, its index and its kind), not the SDK's random one, so that
    an unchanged view is the same blueprint entity in the next layout."""
    import uuid
    kind = getattr(node, "class_identifier", None) or str(getattr(node, "kind", type(node).__name__))
    place = f"{place}/{kind}"
    node.id = uuid.uuid5(uuid.NAMESPACE_URL, f"collabviz-blueprint:{place}")
    if hasattr(node, "class_identifier"):   # a view: its ``contents`` are entity queries, not children
        return
    for i, child in enumerate(node.contents):
        _stable_ids(child, f"{place}/{i}")


def component_batches(entities):
    """The component batches ``log(path, *entities)`` sends (archetypes and batches alike)."""
    for entity in entities:
        yield from (entity.as_component_batches() if hasattr(entity, "as_component_batches") else entity)


def _batches(entities) -> list:
    """The components ``entities`` log, as (descriptor, Arrow array) pairs."""
    return [(str(batch.component_descriptor()), batch.as_arrow_array()) for batch in component_batches(entities)]


def _same(before: list | None, now: list) -> bool:
    return before is not None and len(before) == len(now) and all(
        d0 == d1 and a0.equals(a1) for (d0, a0), (d1, a1) in zip(before, now))
