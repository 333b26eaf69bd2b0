<?xml version="1.0" encoding="utf-8"?>
<!-- The first scenario of the UTSim paper (basic operation): three UAVs fly to three
     targets past a tall building and a house, with no collision. Coordinates as in
     Unity: y is up. -->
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
      <x>60</x> <y>55</y> <z>10</z>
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
      <string>move x-20 y55 z-40</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position>
      <x>80</x> <y>45</y> <z>-10</z>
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
      <string>move x0 y45 z-70</string>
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
      <x>55</x> <y>18</y> <z>-30</z>
    </position>
    <scale>
      <x>12</x> <y>36</y> <z>12</z>
    </scale>
    <rotation>
      <x>0</x> <y>0</y> <z>0</z>
    </rotation>
    <name>Passive Object 2</name>
    <prefabName>Cube</prefabName>
  </objectState>
</ArrayOfObjectState>
