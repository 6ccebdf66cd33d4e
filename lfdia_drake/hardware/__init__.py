"""The real arm (thesis Chapter 6, design card): UR RTDE protocol pieces,
limits and safety logic that the hardware station uses.
"""
