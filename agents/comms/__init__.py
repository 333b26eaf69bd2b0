"""What the agents say and hear: the paper's messages, the run's inputs, and ground control's link.

==============  ===============================================================
module          holds
==============  ===============================================================
``rows``        picking the host's UAV rows out of a StateFrame or a delivery by id
``broadcast``   periodic status messages
``status``      status-change messages
``requests``    requests and acknowledgements between UAVs
``sites``       ground stations and satellites the host runs beside its UAVs
``received``    what each UAV has heard (counts, last message per sender)
``deliveries``  delivery batches waiting to be consumed, per medium and tick
``link``        the zenoh side: subscriptions, the frame queue, publishing
``announce``    STATUSTEXT announcements to ground control, worded as PX4's
``datalink``    the data-link loss failsafe (ground control's heartbeats stop)
==============  ===============================================================

It builds on ``agents.core`` and ``agents.safety``.
"""
