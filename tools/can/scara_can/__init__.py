"""scara_can: the host side of the SCARA drive CAN protocol in Python.

The protocol's one source of truth is firmware/protocol/scara_can.dbc (shipped inside this
package); everything here reads it through cantools, by name. Tables are read with the one
Python table reader, scara_ref.vtab (reference_py).

    scara_can.load_dbc()                  the DBC as a cantools database
    scara_can.joint_blob(table, joint)    the upload blob of one joint (header + its records)
    scara_can.read_log(path)              drive log records (LOG_Nn) of a recorded run -> arrays
    scara_can.read_run(path, n)           the same, aligned across nodes, every record required

Programs: scara-can-stream (the python-can streamer), scara-can-monitor (decode a bus or a
log), scara-can-log (a recorded run's drive records to NumPy). Recording itself is python-can's
own logger: `python -m can.logger -i socketcan -c vcan0 -f run.log`.
"""

from .drivelog import LogError, LogRun, read_log, read_run
from .protocol import DBC_PATH, joint_blob, load_dbc

__all__ = ["DBC_PATH", "LogError", "LogRun", "joint_blob", "load_dbc", "read_log", "read_run"]
