<?xml version='1.0' encoding='UTF-8'?>
<!-- PlotJuggler layout for mos_monitor: File > Load layout, then start the
     "ROS2 Topic Subscriber" streamer (it subscribes to the topics listed below). -->
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab tab_name="margins" containers="1">
   <Container>
    <DockSplitter orientation="-" sizes="0.4;0.3;0.15;0.15" count="4">
     <DockArea name="primary model margins (m)">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0" right="10" top="0.3" bottom="-0.1"/>
       <limitY/>
       <curve name="/mos_monitor/margin/forward/data" color="#1f77b4"/>
       <curve name="/mos_monitor/margin/backward/data" color="#d62728"/>
       <curve name="/mos_monitor/margin/left/data" color="#9467bd"/>
       <curve name="/mos_monitor/margin/right/data" color="#8c564b"/>
       <curve name="/mos_monitor/margin/min/data" color="#000000"/>
      </plot>
     </DockArea>
     <DockArea name="minimum margin per model (m)">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0" right="10" top="0.3" bottom="-0.1"/>
       <limitY/>
       <curve name="/mos_monitor/hof/margin/min/data" color="#7f7f7f"/>
       <curve name="/mos_monitor/nsh/margin/min/data" color="#1f77b4"/>
       <curve name="/mos_monitor/sh/margin/min/data" color="#ff7f0e"/>
      </plot>
     </DockArea>
     <DockArea name="step predicted (1 = yes)">
      <plot mode="TimeSeries" style="Steps" flip_x="false" flip_y="false">
       <range left="0" right="10" top="1.1" bottom="-0.1"/>
       <limitY/>
       <curve name="/mos_monitor/step_predicted/data" color="#d62728"/>
       <curve name="/mos_monitor/hof/step_predicted/data" color="#7f7f7f"/>
       <curve name="/mos_monitor/nsh/step_predicted/data" color="#1f77b4"/>
       <curve name="/mos_monitor/sh/step_predicted/data" color="#ff7f0e"/>
      </plot>
     </DockArea>
     <DockArea name="extrapolated CoM in the BoS frame (m)">
      <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">
       <range left="0" right="10" top="0.3" bottom="-0.1"/>
       <limitY/>
       <curve name="/mos_monitor/xcom/point/x" color="#2ca02c"/>
       <curve name="/mos_monitor/xcom/point/y" color="#17becf"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
 <Plugins>
  <plugin ID="ROS2 Topic Subscriber">
   <use_header_stamp value="false"/>
   <discard_large_arrays value="true"/>
   <max_array_size value="100"/>
   <boolean_strings_to_number value="true"/>
   <remove_suffix_from_strings value="true"/>
   <selected_topics>
    <topic name="/mos_monitor/margin/forward"/>
    <topic name="/mos_monitor/margin/backward"/>
    <topic name="/mos_monitor/margin/left"/>
    <topic name="/mos_monitor/margin/right"/>
    <topic name="/mos_monitor/margin/min"/>
    <topic name="/mos_monitor/step_predicted"/>
    <topic name="/mos_monitor/hof/margin/min"/>
    <topic name="/mos_monitor/nsh/margin/min"/>
    <topic name="/mos_monitor/sh/margin/min"/>
    <topic name="/mos_monitor/hof/step_predicted"/>
    <topic name="/mos_monitor/nsh/step_predicted"/>
    <topic name="/mos_monitor/sh/step_predicted"/>
    <topic name="/mos_monitor/xcom"/>
    <topic name="/diagnostics"/>
   </selected_topics>
  </plugin>
 </Plugins>
 <previouslyLoaded_Datafiles/>
 <previouslyLoaded_Streamer name="ROS2 Topic Subscriber"/>
 <customMathEquations/>
 <snippets/>
</root>
