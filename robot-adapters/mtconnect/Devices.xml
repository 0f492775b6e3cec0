<?xml version="1.0" encoding="UTF-8"?>
<!--
  tend's MTConnect device: the data items tend's SHDR adapter (robot-adapters/src/sink/shdr.rs)
  writes, with DataItem ids equal to its SHDR keys. For deploy/: copy into the agent's Devices.xml
  and point an Adapter at tend's [shdr] listen address, e.g. in agent.cfg:

      Devices = Devices.xml
      Adapters { tend-cnc { Host = 127.0.0.1; Port = 7878; Device = tend-cnc } }

  Several tend machines on one agent: DataItem ids must be unique in the agent, so give them a prefix
  (id="m1_execution") and keep name="execution" (the agent matches SHDR keys by id or name within
  the adapter's device).
  path_feedrate: tend sends the number the screen shows. nativeUnits says what that is
  (MILLIMETER/MINUTE on metric Fanuc/Haas/Siemens screens; INCH/MINUTE on inch machines); the agent
  converts to MILLIMETER/SECOND.
-->
<MTConnectDevices xmlns="urn:mtconnect.org:MTConnectDevices:2.0"
                  xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
  <Header creationTime="2026-12-13T15:00:00Z" sender="tend" instanceId="1" version="2.0"
          bufferSize="131072" assetBufferSize="1024" assetCount="0"/>
  <Devices>
    <Device id="tend-cnc" name="tend-cnc" uuid="tend-cnc-1">
      <Description manufacturer="tend">A CNC read from its HMI screen by tend</Description>
      <DataItems>
        <DataItem category="EVENT" id="avail" name="avail" type="AVAILABILITY"/>
      </DataItems>
      <Components>
        <Controller id="cont" name="controller">
          <DataItems>
            <DataItem category="EVENT" id="estop" name="estop" type="EMERGENCY_STOP"/>
            <DataItem category="EVENT" id="mode" name="mode" type="CONTROLLER_MODE"/>
            <DataItem category="CONDITION" id="system" name="system" type="SYSTEM"/>
          </DataItems>
          <Components>
            <Path id="path" name="path">
              <DataItems>
                <DataItem category="EVENT" id="execution" name="execution" type="EXECUTION"/>
                <DataItem category="EVENT" id="program" name="program" type="PROGRAM"/>
                <DataItem category="EVENT" id="block" name="block" type="BLOCK"/>
                <DataItem category="EVENT" id="line" name="line" type="LINE_NUMBER" subType="ABSOLUTE"/>
                <DataItem category="SAMPLE" id="path_feedrate" name="path_feedrate" type="PATH_FEEDRATE"
                          subType="ACTUAL" units="MILLIMETER/SECOND" nativeUnits="MILLIMETER/MINUTE"/>
                <DataItem category="EVENT" id="partcount" name="partcount" type="PART_COUNT" subType="ALL"/>
              </DataItems>
            </Path>
          </Components>
        </Controller>
        <Axes id="axes" name="axes">
          <Components>
            <Rotary id="spindle" name="C">
              <DataItems>
                <DataItem category="SAMPLE" id="Srpm" name="Srpm" type="ROTARY_VELOCITY"
                          subType="ACTUAL" units="REVOLUTION/MINUTE" nativeUnits="REVOLUTION/MINUTE"/>
              </DataItems>
            </Rotary>
          </Components>
        </Axes>
      </Components>
    </Device>
  </Devices>
</MTConnectDevices>
