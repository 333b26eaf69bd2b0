"""The autopilot core: what each vehicle is, where it is told to go, and how it gets there.

==============  ===============================================================
module          holds
==============  ===============================================================
``airframes``   static per-UAV parameters (mass, thrust, drag, battery ...)
``battery``     state of charge, drained by the thrust the world reports
``params``      the autopilot parameters (PX4 names) that change behaviour
``nav``         navigation state (mode, target, armed, PX4 flight mode ...)
``guidance``    the velocity and heading setpoints toward the current target
``cmd``         what a command is: Cmd, the MAV_RESULT names, mission items
``commands``    the one command handler: MAV_CMD in, navigation state out; it
                arms, disarms, chooses flight modes and hands the rest to:
``moves``       take off, land, return, reposition, orbit, speed, loiter, home
``frames``      positions in commands (geodetic, above home or ground) in metres
``setpoints``   offboard setpoints and whether their stream goes on
``power``       UTSim's power switch, recharge and refuel at stations
``mission``     uploaded MAVLink missions, flown through the command handler
``plan``        the UTSim command lists, issued as MAV_CMD commands
==============  ===============================================================

It imports nothing of the agents service but ``agents.errors``.
"""
