<?xml version="1.0" encoding="utf-8"?>
<!-- Two UAVs flying head-on at the same altitude: they collide unless something avoids. -->
<ArrayOfObjectState xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
  <environment>
    <periodicMessagePeriod>0.5</periodicMessagePeriod>
    <seed>1</seed>
  </environment>
  <objectState xsi:type="uavObjectState">
    <position><x>-25</x><y>20</y><z>0</z></position>
    <name>west</name>
    <prefabName>basicDrone</prefabName>
    <cmdList><string>setSpeed 5</string><string>move x25 y20 z0</string></cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>25</x><y>20</y><z>0</z></position>
    <name>east</name>
    <prefabName>basicDrone</prefabName>
    <cmdList><string>setSpeed 5</string><string>move x-25 y20 z0</string></cmdList>
  </objectState>
</ArrayOfObjectState>
