"""MAVLink 2 endpoints: every selected UAV is a PX4-like vehicle ground-control software can fly.

==============  ===========================================================
module          holds
==============  ===========================================================
``config``      MavlinkConfig, which vehicles get endpoints (--mavlink), signing keys
``udp``         one vehicle's UDP socket and MAVLink codec (signing, counters)
``telemetry``   the streamed messages, built from the autopilots' state
``vehicle``     the protocol of one vehicle: commands, parameters, missions
``endpoints``   all of a host's vehicles: poll, stream, report ports
==============  ===========================================================

Commands go to the same ``agents.core.commands.CommandHandler`` the scenario plans use.
"""
