"""Loggers of the closed loop at the camera period, and what they recorded."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiagramBuilder, OutputPort
from pydrake.systems.primitives import VectorLogSink

__all__ = ["add_loggers", "read_logs"]


def add_loggers(
    builder: DiagramBuilder, ports: dict[str, OutputPort], period: float
) -> dict[str, VectorLogSink]:
    """One ``VectorLogSink`` named ``<name>_logger`` per port, sampled every ``period`` s."""
    loggers = {}
    for name, port in ports.items():
        logger = builder.AddNamedSystem(f"{name}_logger", VectorLogSink(port.size(), period))
        builder.Connect(port, logger.get_input_port())
        loggers[name] = logger
    return loggers


def read_logs(
    loggers: dict[str, VectorLogSink], context: Context
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(times (K,), {name: (K, size) samples}) from the loggers in a root ``context``."""
    data, times = {}, np.zeros(0)
    for name, logger in loggers.items():
        log = logger.FindLog(context)
        data[name] = log.data().T.copy()
        times = log.sample_times().copy()
    return times, data
