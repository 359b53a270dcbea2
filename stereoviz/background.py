"""Run the stages of a frame loop in background threads, in order, with bounded memory.

``stereoviz process`` spends most of a frame in onnxruntime, which releases the GIL and leaves
part of a core idle on this project's reference 2-core machine. Reading + decoding the next
frame (cv2 and zstd also release the GIL) and detecting in it while the main thread estimates,
updates the costmaps and writes the previous one hides most of the work outside the network.
:func:`background_map` is the one primitive: ``fn`` over ``items`` in a worker thread, results
yielded in input order through a bounded queue, so at most ``depth`` results wait in memory.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")

_DONE = object()


class _Failure:
    def __init__(self, exc: BaseException) -> None:
        self.exc = exc


def background_map(
    fn: Callable[[T], R] | None, items: Iterable[T], *, depth: int = 2, name: str = "stage"
) -> Iterator[R]:
    """``fn(item)`` for each of ``items`` (``fn=None``: the items themselves), computed in a
    worker thread up to ``depth`` results ahead of the consumer, yielded in order.

    Both the iteration of ``items`` and ``fn`` run in the worker. An exception there is raised
    in the consumer at the position where it happened (earlier results are yielded first).
    Closing the returned generator (``break``, an exception in the consumer, garbage
    collection) stops the worker at its next put and joins it.
    """
    if depth < 1:
        raise ValueError(f"background_map depth: expected >= 1, got {depth}")
    out: queue.Queue[Any] = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(value: Any) -> bool:
        while not stop.is_set():
            try:
                out.put(value, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def work() -> None:
        it = iter(items)
        try:
            for item in it:
                if not put(item if fn is None else fn(item)):
                    return
        except BaseException as exc:  # noqa: BLE001 - handed to the consumer, re-raised there
            put(_Failure(exc))
            return
        finally:
            # A generator upstream (another background_map, a reader) is closed by the thread
            # that iterates it, so its own clean-up runs now rather than at garbage collection.
            close = getattr(it, "close", None)
            if close is not None:
                close()
        put(_DONE)

    worker = threading.Thread(target=work, name=f"stereoviz-{name}", daemon=True)
    worker.start()
    try:
        while True:
            value = out.get()
            if value is _DONE:
                return
            if isinstance(value, _Failure):
                raise value.exc
            yield value
    finally:
        stop.set()
        worker.join()
