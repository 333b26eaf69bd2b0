"""UTSim world service: sim time, the scene, the vehicles, collisions, sensing, the lockstep barrier.

==================  ===========================================================
module              holds
==================  ===========================================================
``fleet``           per-UAV state and setpoints, struct-of-arrays
``control``         the vehicles' inner loop: velocity setpoint in, thrust out
``flight``          one control period: the inner loop and the point mass every physics step
``collisions``      swept collision tests along every step of a period's path
``sensing``         what each UAV senses, as changes
``scene``           the pybullet scene: objects, batched ray tests
``moving``          moving objects along their loops
``weather``         the wind and its gusts
``events``          events read off status changes
``participants``    who takes part, UAV ownership, losses
``service``         ``WorldConfig`` and ``main``: the tick loop and its zenoh side
==================  ===========================================================
"""
