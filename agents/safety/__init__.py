"""What a vehicle does when something goes wrong, as PX4's commander does it.

===============  ==============================================================
module           holds
===============  ==============================================================
``failsafe``     the actions a failsafe takes (hold, return, land, terminate)
``offboard``     the offboard loss failsafe (COM_OF_LOSS_T, COM_OBL_RC_ACT)
``autodisarm``   disarming on the ground (COM_DISARM_LAND, COM_DISARM_PRFLT)
``malfunction``  injected equipment malfunctions, from the scenario
===============  ==============================================================

It builds on ``agents.core``.
"""
