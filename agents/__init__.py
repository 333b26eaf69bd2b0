"""UTSim agents service: an agent host flying any number of simulated autopilots.

The autopilots are each vehicle's navigator and commander; the inner loop that flies
their velocity setpoints (the velocity controller) is part of the vehicle, in the world.
The host keeps its fleet as struct-of-arrays (one numpy row per UAV) and runs the
per-tick loop (one tick: one control period) vectorized; per-UAV Python runs only when a UAV's command starts or
ends, or a MAVLink message arrives. Scenario command lists, missions and ground
stations all steer through the same ``core.commands.CommandHandler``.

=================  ============================================================
package / module   holds
=================  ============================================================
``core``           the autopilot core: airframes, battery, parameters, navigation
                   state, guidance, the command handler, missions, command lists
``safety``         failsafes: offboard loss, automatic disarming, malfunctions
``comms``          the paper's messages (periodic, status change, requests), what
                   each UAV heard, the run's inputs (frames, deliveries), the
                   zenoh link, STATUSTEXT announcements, the data-link failsafe
``avoidance``      pluggable sense-and-avoid, and the sensors it sees through
``planning``       path planning around the scene's obstacles
``autopilot``      the per-tick step tying the above together (no zenoh)
``attach``         giving the autopilots the scenario's avoidance and planner
``mavlink``        MAVLink 2 endpoints (UDP, signing, telemetry, protocol, bridge)
``config``         what ``utsim agents`` reads from its command line
``host``           ``main``: join, serve ticks, end
=================  ============================================================

Each layer imports only those listed above it (tests/test_layers.py checks it).
Nothing here imports ``world``, ``medium`` or ``recorder``: only ``utsim``.
"""
