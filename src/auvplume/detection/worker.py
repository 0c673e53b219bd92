"""A thread that processes finished sweeps in order, so a MOOS app's mail keeps flowing while
one sweep is gridded, clustered, georeferenced and saved (pPlumeDetector's worker)."""
from __future__ import annotations

import queue
import sys
import threading
import time
import traceback
from dataclasses import dataclass

from auvplume.detection.pipeline import FinishedSweep
from auvplume.detection.products import ProductWriter


@dataclass
class SweepOutcome:
    """A sweep the worker is done with: its result, or why there is none."""
    finished: FinishedSweep
    result: object | None
    error: str | None = None          # the sweep could not be processed
    product_error: str | None = None  # it was processed, but its images/text were not saved
    products_secs: float = 0.0        # time spent saving its images and text


class SweepWorker:
    """One thread that processes sweeps in order, so clustering never blocks the mail."""

    def __init__(self, products: ProductWriter):
        self.products = products
        self._jobs: queue.Queue[FinishedSweep | None] = queue.Queue()
        self._done: queue.Queue[SweepOutcome] = queue.Queue()
        self._thread = threading.Thread(target=self._run, name="pPlumeDetector-sweeps", daemon=True)
        self._thread.start()

    @property
    def backlog(self) -> int:
        return self._jobs.qsize()

    def submit(self, finished: FinishedSweep) -> None:
        self._jobs.put(finished)

    def finished(self) -> list[SweepOutcome]:
        out = []
        while True:
            try:
                out.append(self._done.get_nowait())
            except queue.Empty:
                return out

    def stop(self, timeout: float) -> bool:
        """Finish the sweeps already queued (up to ``timeout`` s); True when all were done."""
        self._jobs.put(None)
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def _run(self) -> None:
        while (job := self._jobs.get()) is not None:
            self._done.put(self._process(job))

    def _process(self, finished: FinishedSweep) -> SweepOutcome:
        try:
            result = finished.process()
        except Exception as exc:  # a bad sweep is reported and skipped; the app keeps running
            traceback.print_exc(file=sys.stderr)
            return SweepOutcome(finished, None, error=f"scan {finished.scan}: {type(exc).__name__}: {exc}")
        started = time.perf_counter()
        try:
            self.products.save_sweep(finished, result, total_secs=result.total_secs + time.perf_counter() - started)
        except Exception as exc:
            return SweepOutcome(finished, result, product_error=f"scan {finished.scan} products: {exc}")
        return SweepOutcome(finished, result, products_secs=time.perf_counter() - started)
