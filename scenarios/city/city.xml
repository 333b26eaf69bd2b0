<?xml version="1.0" encoding="utf-8"?>
<!-- A small city: office towers, a round tower, a hospital and a depot with landing pads on the ground,
     a control ground station, a satellite, a steady westerly wind with gusts and light rain,
     and a flock of birds circling the park. Couriers deliver parcels, a medical drone flies
     to the hospital and recharges there, a fuel-powered surveyor circles the district.
     UAV types come from uav_types.xml beside this file. Coordinates as in Unity: y is up. -->
<ArrayOfObjectState xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
                    xmlns:xsd="http://www.w3.org/2001/XMLSchema">
  <environment>
    <origin><latitude>47.3977</latitude> <longitude>8.5456</longitude> <altitude>488</altitude></origin>
    <area>
      <min><x>-400</x> <y>0</y> <z>-400</z></min>
      <max><x>400</x> <y>150</y> <z>400</z></max>
    </area>
    <weather>
      <wind><x>3</x> <y>0</y> <z>0.5</z></wind>
      <gust>1.0</gust>
      <rain>2.5</rain>
    </weather>
    <medium>
      <fading>logDistance</fading>
      <pathLossExponent>2.7</pathLossExponent>
      <shadowing>4</shadowing>
      <rainAttenuation>0.5</rainAttenuation>
      <slotCapacity>20</slotCapacity>
      <latency>0.002</latency>
      <latencyPerKm>0.0033</latencyPerKm>
    </medium>
    <periodicMessagePeriod>2</periodicMessagePeriod>
    <physicsStep>0.02</physicsStep>
    <seed>7</seed>
  </environment>

  <!-- stations, ground station, satellite -->
  <objectState xsi:type="stationObjectState">
    <position><x>-150</x> <y>0</y> <z>-150</z></position>
    <name>depot</name>
    <chargeTime>120</chargeTime>
  </objectState>
  <objectState xsi:type="stationObjectState">
    <position><x>200</x> <y>0</y> <z>140</z></position>
    <name>hospital</name>
    <chargeTime>60</chargeTime>
  </objectState>
  <objectState xsi:type="stationObjectState">
    <position><x>200</x> <y>0</y> <z>-250</z></position>
    <name>airfield</name>
    <chargeTime>300</chargeTime>
  </objectState>
  <objectState xsi:type="groundStationObjectState">
    <position><x>0</x> <y>5</y> <z>-250</z></position>
    <name>control tower</name>
    <range>600</range>
  </objectState>
  <objectState xsi:type="satelliteObjectState">
    <position><x>0</x> <y>550000</y> <z>0</z></position>
    <name>weather satellite</name>
    <footprint>5000</footprint>
  </objectState>

  <!-- buildings -->
  <objectState xsi:type="visibleObjectState">
    <position><x>-40</x> <y>45</y> <z>20</z></position>
    <scale><x>30</x> <y>90</y> <z>30</z></scale>
    <name>office tower A</name>
    <prefabName>Cube</prefabName>
  </objectState>
  <objectState xsi:type="visibleObjectState">
    <position><x>40</x> <y>30</y> <z>-30</z></position>
    <scale><x>40</x> <y>60</y> <z>25</z></scale>
    <rotation><x>0</x> <y>30</y> <z>0</z></rotation>
    <name>office tower B</name>
    <prefabName>Cube</prefabName>
  </objectState>
  <objectState xsi:type="visibleObjectState">
    <position><x>-100</x> <y>55</y> <z>120</z></position>
    <scale><x>20</x> <y>55</y> <z>20</z></scale>
    <name>round tower</name>
    <prefabName>Cylinder</prefabName>
  </objectState>
  <objectState xsi:type="visibleObjectState">
    <position><x>160</x> <y>15</y> <z>140</z></position>
    <scale><x>50</x> <y>30</y> <z>35</z></scale>
    <name>hospital building</name>
    <prefabName>Cube</prefabName>
  </objectState>

  <!-- a flock of birds circling the park -->
  <objectState xsi:type="movingObjectState">
    <position><x>60</x> <y>35</y> <z>60</z></position>
    <scale><x>0.6</x> <y>0.6</y> <z>0.6</z></scale>
    <name>bird 1</name>
    <prefabName>Bird</prefabName>
    <speed>9</speed>
    <waypoints>
      <waypoint><x>100</x> <y>38</y> <z>60</z></waypoint>
      <waypoint><x>100</x> <y>36</y> <z>100</z></waypoint>
      <waypoint><x>60</x> <y>34</y> <z>100</z></waypoint>
    </waypoints>
  </objectState>
  <objectState xsi:type="movingObjectState">
    <position><x>64</x> <y>37</y> <z>62</z></position>
    <scale><x>0.6</x> <y>0.6</y> <z>0.6</z></scale>
    <name>bird 2</name>
    <prefabName>Bird</prefabName>
    <speed>9</speed>
    <waypoints>
      <waypoint><x>104</x> <y>40</y> <z>62</z></waypoint>
      <waypoint><x>104</x> <y>38</y> <z>102</z></waypoint>
      <waypoint><x>64</x> <y>36</y> <z>102</z></waypoint>
    </waypoints>
  </objectState>

  <!-- UAVs -->
  <objectState xsi:type="uavObjectState">
    <position><x>-150</x> <y>0</y> <z>-146</z></position>
    <name>courier 1</name>
    <prefabName>courier</prefabName>
    <cmdList>
      <string>takeoff 60</string>
      <string>setSpeed 10</string>
      <string>move x120 y60 z-100</string>
      <string>land</string>
      <string>wait 20</string>
      <string>takeoff 60</string>
      <string>gotoStation depot</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>-146</x> <y>0</y> <z>-150</z></position>
    <name>courier 2</name>
    <prefabName>courier</prefabName>
    <cmdList>
      <string>wait 15</string>
      <string>takeoff 100</string>
      <string>setSpeed 12</string>
      <string>move x-40 y100 z200</string>
      <string>setAltitude 70</string>
      <string>move x-200 y70 z250</string>
      <string>land</string>
      <string>powerOff</string>
    </cmdList>
    <uavData>
      <KeyValuePairOfStringString><Key>mass</Key><Value>4.2</Value></KeyValuePairOfStringString>
    </uavData>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>-154</x> <y>0</y> <z>-150</z></position>
    <name>medical 1</name>
    <prefabName>medical</prefabName>
    <cmdList>
      <string>takeoff 80</string>
      <string>setSpeed 16</string>
      <string>gotoStation hospital</string>
      <string>recharge</string>
      <string>takeoff 75</string>
      <string>move x-100 y75 z-200</string>
      <string>land</string>
    </cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>200</x> <y>0</y> <z>-250</z></position>
    <name>surveyor 1</name>
    <prefabName>surveyor</prefabName>
    <cmdList>
      <string>takeoff 120</string>
      <string>setSpeed 15</string>
      <string>move x250 y120 z250</string>
      <string>move x-250 y120 z250</string>
      <string>move x-250 y120 z-250</string>
      <string>gotoStation airfield</string>
      <string>refuel</string>
    </cmdList>
  </objectState>
</ArrayOfObjectState>
