<?xml version="1.0" encoding="utf-8"?>
<!-- The second scenario of the UTSim paper (periodic messages): ten UAVs take off from one
     launch pad, one after the other over the first ~130 s, fly outward in ten directions at the
     same speed, and land and power off at their targets between ~560 s and ~1,100 s. They
     broadcast periodic messages every 10 s while powered. Coordinates as in Unity: y is up. -->
<ArrayOfObjectState xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
                    xmlns:xsd="http://www.w3.org/2001/XMLSchema">
  <environment>
    <periodicMessagePeriod>10</periodicMessagePeriod>
    <physicsStep>0.02</physicsStep>
    <seed>2</seed>
  </environment>
  <objectState xsi:type="uavObjectState">
    <position><x>2.0</x> <y>0</y> <z>0.0</z></position>
    <name>drone 1</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>powerOn</string>
      <string>takeoff 30</string>
      <string>setSpeed 5</string>
      <string>move x2627 y30 z0</string>
      <string>land</string>
      <string>powerOff</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>1.618</x> <y>0</y> <z>1.176</z></position>
    <name>drone 2</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>wait 14.4</string>
      <string>powerOn</string>
      <string>takeoff 30</string>
      <string>setSpeed 5</string>
      <string>move x2309.7 y30 z1678.1</string>
      <string>land</string>
      <string>powerOff</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>0.618</x> <y>0</y> <z>1.902</z></position>
    <name>drone 3</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>wait 28.9</string>
      <string>powerOn</string>
      <string>takeoff 30</string>
      <string>setSpeed 5</string>
      <string>move x952.5 y30 z2931.6</string>
      <string>land</string>
      <string>powerOff</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>-0.618</x> <y>0</y> <z>1.902</z></position>
    <name>drone 4</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>wait 43.3</string>
      <string>powerOn</string>
      <string>takeoff 30</string>
      <string>setSpeed 5</string>
      <string>move x-1023 y30 z3148.5</string>
      <string>land</string>
      <string>powerOff</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>-1.618</x> <y>0</y> <z>1.176</z></position>
    <name>drone 5</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>wait 57.8</string>
      <string>powerOn</string>
      <string>takeoff 30</string>
      <string>setSpeed 5</string>
      <string>move x-2862.3 y30 z2079.6</string>
      <string>land</string>
      <string>powerOff</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>-2.0</x> <y>0</y> <z>0.0</z></position>
    <name>drone 6</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>wait 72.2</string>
      <string>powerOn</string>
      <string>takeoff 30</string>
      <string>setSpeed 5</string>
      <string>move x-3766 y30 z0</string>
      <string>land</string>
      <string>powerOff</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>-1.618</x> <y>0</y> <z>-1.176</z></position>
    <name>drone 7</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>wait 86.7</string>
      <string>powerOn</string>
      <string>takeoff 30</string>
      <string>setSpeed 5</string>
      <string>move x-3230.8 y30 z-2347.3</string>
      <string>land</string>
      <string>powerOff</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>-0.618</x> <y>0</y> <z>-1.902</z></position>
    <name>drone 8</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>wait 101.1</string>
      <string>powerOn</string>
      <string>takeoff 30</string>
      <string>setSpeed 5</string>
      <string>move x-1304.5 y30 z-4014.9</string>
      <string>land</string>
      <string>powerOff</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>0.618</x> <y>0</y> <z>-1.902</z></position>
    <name>drone 9</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>wait 115.6</string>
      <string>powerOn</string>
      <string>takeoff 30</string>
      <string>setSpeed 5</string>
      <string>move x1374.8 y30 z-4231.3</string>
      <string>land</string>
      <string>powerOff</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>1.618</x> <y>0</y> <z>-1.176</z></position>
    <name>drone 10</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>wait 130</string>
      <string>powerOn</string>
      <string>takeoff 30</string>
      <string>setSpeed 5</string>
      <string>move x3783.8 y30 z-2749.1</string>
      <string>land</string>
      <string>powerOff</string>
    </cmdList>
  </objectState>
</ArrayOfObjectState>
