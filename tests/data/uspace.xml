<?xml version="1.0" encoding="utf-8"?>
<!-- Two deliveries whose straight tracks cross at the origin at the same time, under a U-space service:
     b asks after a (its id is higher), and is delayed until a's volumes near the crossing are past. -->
<ArrayOfObjectState xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
  <environment>
    <airspace remoteId="true">
      <uspace buffer="15" verticalBuffer="5" timeBuffer="3" maxDelay="120" piece="5"/>
    </airspace>
  </environment>
  <objectState xsi:type="uavObjectState">
    <position><x>-60</x><y>0</y><z>0</z></position>
    <scale><x>1</x><y>1</y><z>1</z></scale><rotation><x>0</x><y>0</y><z>0</z></rotation>
    <name>a</name><prefabName>basicDrone</prefabName>
    <cmdList><string>setSpeed 10</string><string>takeoff 20</string><string>move x60 y20 z0</string><string>land</string></cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>0</x><y>0</y><z>-60</z></position>
    <scale><x>1</x><y>1</y><z>1</z></scale><rotation><x>0</x><y>0</y><z>0</z></rotation>
    <name>b</name><prefabName>basicDrone</prefabName>
    <cmdList><string>setSpeed 10</string><string>takeoff 20</string><string>move x0 y20 z60</string><string>land</string></cmdList>
  </objectState>
</ArrayOfObjectState>
