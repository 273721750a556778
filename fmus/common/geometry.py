"""The fish's geometry of Table 1 and Section 2.1, shared by every component that needs it.

The plant's parameters default to these lengths; the controller takes the link lengths for the tail-tip
excursion of its bio table, and the flow field the pressure points of the fish at rest for the query points
before the first connection. One source here, so no component imports another's package (each FMU ships
only its own folder and this framework).
"""

from __future__ import annotations

L1 = 0.24  #: Body link length, joint 1 to joint 2 [m] (Section 2.1).
L2 = 0.16  #: Tail link length [m] (Section 2.1).
LD1 = 0.12  #: Joint 1 to the body pressure point P1 [m] (Table 1).
LD2 = 0.12  #: Joint 2 to the tail pressure point P2 [m] (Table 1).
M1 = 0.4  #: Body link mass [kg] (Table 1).
M2 = 0.5  #: Tail link mass [kg] (Table 1).
X_0 = 0.0  #: Head position at rest, world frame [m] (the plant's default start).
