"""UTSim agents service: an agent host flying any number of simulated autopilots.

The autopilots are each vehicle's navigator and commander; the inner loop that flies
their velocity setpoints (the velocity controller) is part of the vehicle, in the world.
The host keeps its fleet as struct-of-arrays (one numpy row per UAV) and runs the
per-tick loop (one tick: one control period) vectorized; per-UAV Python runs only when a UAV's command starts or
ends, or a MAVLink message arrives. Scenario command lists, missions and ground
stations all steer through the same ``commands.CommandHandler``.

==================  ===========================================================
module              holds
==================  ===========================================================
``fleet``           static per-UAV parameters (mass, thrust, drag, battery ...)
``nav``             navigation state (mode, target, armed, PX4 flight mode ...)
``commands``        the one command handler: MAV_CMD in, navigation state out
``params``          the autopilot parameters (PX4 names) that change behaviour
``plan``            the UTSim command lists, issued as MAV_CMD commands
``mission``         uploaded MAVLink missions, flown through the command handler
``mavlink``         MAVLink 2 endpoints (UDP, signing, telemetry, protocol, bridge)
``guidance``        the velocity and heading setpoints toward the current target
``battery``         state of charge, drained by the thrust the world reports
``offboard``        the offboard loss failsafe (COM_OF_LOSS_T, COM_OBL_RC_ACT)
``broadcast``       periodic status messages
``received``        what each UAV has heard (counts, last message per sender)
``rows``            picking the host's UAV rows out of a StateFrame by id
``autopilot``       the per-tick step tying the above together (no zenoh)
``deliveries``      delivery batches waiting to be consumed, per medium and tick
``link``            the zenoh side: subscriptions, the frame queue, publishing
``host``            ``AgentHostConfig`` and ``main``: join, serve ticks, end
==================  ===========================================================

Nothing here imports ``world``, ``medium`` or ``recorder``: only ``utsim``.
"""
