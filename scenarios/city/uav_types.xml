<?xml version="1.0" encoding="utf-8"?>
<!-- UAV types of the city example; scenarios in this folder find this catalogue by its name.
     Values a type leaves out come from its base (default: the built-in basicDrone). -->
<uavTypes>
  <uavType name="courier">
    <aircraftType>multirotor</aircraftType>
    <dimensions><x>0.8</x> <y>0.3</y> <z>0.8</z></dimensions>
    <mass>3.5</mass>
    <sensingRange>30</sensingRange>
    <txRange>300</txRange>
    <maxSpeed>14</maxSpeed>
    <maxElevation>120</maxElevation>
    <battery>180</battery>
    <hoverPower>350</hoverPower>
    <priority>1</priority>
  </uavType>
  <uavType name="medical" base="courier">
    <mass>2.5</mass>
    <maxSpeed>18</maxSpeed>
    <priority>5</priority>
  </uavType>
  <uavType name="surveyor">
    <aircraftType>vtol</aircraftType>
    <dimensions><x>2.0</x> <y>0.4</y> <z>1.2</z></dimensions>
    <mass>6</mass>
    <sensingRange>60</sensingRange>
    <txRange>800</txRange>
    <maxSpeed>20</maxSpeed>
    <maxElevation>150</maxElevation>
    <battery>0</battery>
    <hoverPower>0</hoverPower>
    <fuel>1.2</fuel>
    <fuelBurn>0.0004</fuelBurn>
    <priority>2</priority>
  </uavType>
</uavTypes>
