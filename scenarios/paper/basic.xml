<?xml version="1.0" encoding="utf-8"?>
<!-- The first scenario of the UTSim paper (basic operation): three UAVs fly to three
     targets past a tall building and a house, with no collision. UAV 1 and the tall
     building are the paper's own (its appendix); UAV 2, UAV 3 and the house are placed so
     that UAV 1's log shows the paper's timeline in order: the building sensed and lost,
     UAV 2 then UAV 3 sensed, UAV 2 lost, the house sensed, UAV 3 lost, the house lost.
     Coordinates as in Unity: y is up. -->
<ArrayOfObjectState xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
                    xmlns:xsd="http://www.w3.org/2001/XMLSchema">
  <environment>
    <periodicMessagePeriod>5</periodicMessagePeriod>
    <physicsStep>0.02</physicsStep>
    <seed>1</seed>
  </environment>
  <objectState xsi:type="uavObjectState">
    <position>
      <x>-5</x> <y>50</y> <z>16.6</z>
    </position>
    <scale>
      <x>1</x> <y>1</y> <z>1</z>
    </scale>
    <rotation>
      <x>0</x> <y>0</y> <z>0</z>
    </rotation>
    <name>drone 1</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>setSpeed 5</string>
      <string>move x88 y50 z-76.4</string>
    </cmdList>
    <uavData>
      <KeyValuePairOfStringString>
        <Key>mass</Key>
        <Value>4</Value>
      </KeyValuePairOfStringString>
    </uavData>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position>
      <x>-8.5</x> <y>55</y> <z>-58.1</z>
    </position>
    <scale>
      <x>1</x> <y>1</y> <z>1</z>
    </scale>
    <rotation>
      <x>0</x> <y>0</y> <z>0</z>
    </rotation>
    <name>drone 2</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>setSpeed 5</string>
      <string>move x71.5 y55 z44.4</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position>
      <x>76.4</x> <y>45</y> <z>13.1</z>
    </position>
    <scale>
      <x>1</x> <y>1</y> <z>1</z>
    </scale>
    <rotation>
      <x>0</x> <y>0</y> <z>0</z>
    </rotation>
    <name>drone 3</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>setSpeed 5</string>
      <string>move x-5.4 y45 z-88</string>
    </cmdList>
  </objectState>
  <!-- tall building -->
  <objectState xsi:type="visibleObjectState">
    <position>
      <x>0</x> <y>50</y> <z>0</z>
    </position>
    <scale>
      <x>4</x> <y>100</y> <z>4</z>
    </scale>
    <rotation>
      <x>0</x> <y>0</y> <z>0</z>
    </rotation>
    <name>Passive Object 1</name>
    <prefabName>Cube</prefabName>
  </objectState>
  <!-- house -->
  <objectState xsi:type="visibleObjectState">
    <position>
      <x>64.4</x> <y>18</y> <z>-24.7</z>
    </position>
    <scale>
      <x>12</x> <y>36</y> <z>12</z>
    </scale>
    <rotation>
      <x>0</x> <y>45</y> <z>0</z>
    </rotation>
    <name>Passive Object 2</name>
    <prefabName>Cube</prefabName>
  </objectState>
</ArrayOfObjectState>
