"""The session's background threads (the skill estimator, the curriculum's planning) yield the
CPU to the threads the participant depends on (the GUI thread that paints the game, the
runner that paces it).

On a machine whose cores are all busy, the operating system shares them out evenly: at the
end of every trial the filter, the planner and the runner want a core at once, and the GUI
thread waited for one often enough that the game view lost two frames in a row (repaint gaps
of 31 to 39 ms beside a busy-loop process; issue 14). A background thread therefore runs at a
lower priority: a nice value :data:`BACKGROUND_NICE` above the process's. It still gets the CPU
whenever the others do not need it, which is most of the time (the GUI thread paints in a
few ms per frame), so the estimates and plans are barely later.

Only in sessions on the wall clock (the runner passes ``background``): on a virtual clock
(``simulate``, studies) nothing waits for a frame, and the filter is what the session waits for.
Only Linux schedules threads by their own nice value; elsewhere this does nothing.
"""
from __future__ import annotations

import os
import sys
import threading

#: added to a background thread's nice value (Linux; 19 is the largest). 15, not 5: beside a
#: busy loop, nice + 5 still let the game view lose two frames now and then (longest repaint
#: gaps 24 to 37 ms in five one-minute runs), nice + 15 never did (20.5 and 20.8 ms; nice + 0:
#: 65 ms). The planner and the filter need a few percent of a core in a real-time session.
BACKGROUND_NICE = 15


def run_in_background() -> None:
    """Lower the calling thread's scheduling priority by :data:`BACKGROUND_NICE` (Linux only;
    a failure leaves the priority as it was: it is a refinement, not a requirement)."""
    if not sys.platform.startswith("linux"):
        return
    tid = threading.get_native_id()
    try:
        os.setpriority(os.PRIO_PROCESS, tid, min(19, os.getpriority(os.PRIO_PROCESS, tid) + BACKGROUND_NICE))
    except OSError:
        pass
