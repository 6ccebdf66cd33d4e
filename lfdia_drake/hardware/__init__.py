"""The real arm (thesis Chapter 6, design card): UR RTDE protocol pieces,
limits and safety logic that the hardware station uses.

Pure logic, no Drake systems: the RTDE wire format, the model of ur_rtde's
control-script protocol that the simulated controller runs, safety
(limits, clamping, watchdog, stop reasons), the gripper interface and the
guarded ur_rtde connection. The hardware station (Drake side) is
:mod:`lfdia_drake.diagrams.hardware_station`; the simulated controller that
serves these protocols is :mod:`lfdia_drake.apps.ur_sim`.
"""
