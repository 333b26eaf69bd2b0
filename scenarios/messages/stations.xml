<?xml version="1.0" encoding="utf-8"?>
<!-- Messages beyond the periodic broadcast: a control ground station asks drone 3 to climb
     to 40 m (it does), drone 2 to climb to 500 m (refused: above its maximum elevation) and
     drone 5, 1 km away and out of radio range, to slow down (retried, then given up); a
     satellite broadcasts a weather advisory to every UAV in its footprint; drone 4 suffers a
     motor failure at t = 12 s, broadcasts an emergency and lands, and the satellite relays the
     emergency to the ground station. UAVs send status-change messages as they climb and turn.
     Coordinates as in Unity: y is up. -->
<ArrayOfObjectState xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
                    xmlns:xsd="http://www.w3.org/2001/XMLSchema">
  <environment>
    <periodicMessagePeriod>1</periodicMessagePeriod>
    <physicsStep>0.02</physicsStep>
    <seed>5</seed>
    <messages>
      <statusCheckPeriod>0.2</statusCheckPeriod>
      <altitudeChange>3</altitudeChange>
      <directionChange>20</directionChange>
      <speedChange>1.5</speedChange>
      <statusMinInterval>1</statusMinInterval>
      <requestTimeout>1</requestTimeout>
      <requestRetries>2</requestRetries>
    </messages>
    <malfunction uav="drone 4" time="12" response="land">motor failure</malfunction>
  </environment>
  <objectState xsi:type="uavObjectState">
    <position><x>10</x> <y>0</y> <z>0</z></position>
    <name>drone 1</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>takeoff 20</string>
      <string>move x60 y20 z0</string>
      <string>wait 10</string>
      <string>land</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>0</x> <y>0</y> <z>10</z></position>
    <name>drone 2</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>takeoff 20</string>
      <string>move x0 y20 z60</string>
      <string>wait 10</string>
      <string>land</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>-10</x> <y>0</y> <z>0</z></position>
    <name>drone 3</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>takeoff 20</string>
      <string>move x-60 y20 z0</string>
      <string>wait 10</string>
      <string>land</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>0</x> <y>0</y> <z>-10</z></position>
    <name>drone 4</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>takeoff 20</string>
      <string>move x0 y20 z-60</string>
      <string>wait 10</string>
      <string>land</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>1000</x> <y>0</y> <z>0</z></position>
    <name>drone 5</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>takeoff 20</string>
      <string>wait 20</string>
      <string>land</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="groundStationObjectState">
    <position><x>0</x> <y>2</y> <z>0</z></position>
    <name>control</name>
    <range>300</range>
    <script>
      <request time="8" to="drone 3">setAltitude 40</request>
      <request time="9" to="drone 2">setAltitude 500</request>
      <request time="10" to="drone 5">setSpeed 3</request>
    </script>
  </objectState>
  <objectState xsi:type="satelliteObjectState">
    <position><x>0</x> <y>550000</y> <z>0</z></position>
    <name>sat 1</name>
    <footprint>5000</footprint>
    <script>
      <broadcast time="5">weather: wind rising from the west</broadcast>
    </script>
  </objectState>
</ArrayOfObjectState>
