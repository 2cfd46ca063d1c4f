<?xml version="1.0" encoding="UTF-8"?>
<!-- Fails on purpose (FMI 3.0 Co-Simulation, the same C model and value references as
     modelDescription.xml; 0 is time): y = x, x' = u; doStep from t >= t_fail returns
     fail_status, 2 (fmi3Discard, with terminateSimulation) or 3 (fmi3Error).
     "@GUID@" is set by cosim fmu build. -->
<fmiModelDescription fmiVersion="3.0" modelName="faulty" instantiationToken="@GUID@"
  description="Integrator that returns fmi3Discard or fmi3Error from doStep at t >= t_fail"
  generationTool="cosim fmu build" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="faulty" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="true" canSerializeFMUState="true" hasEventMode="false"/>
  <UnitDefinitions>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" description="simulation time"/>
    <Float64 name="u" valueReference="1" causality="input" variability="continuous" start="0"/>
    <Float64 name="y" valueReference="2" causality="output" variability="continuous" initial="calculated" description="the integral of u"/>
    <Float64 name="t_fail" valueReference="3" causality="parameter" variability="fixed" start="0.5" unit="s" description="doStep fails from this time on"/>
    <Int32 name="fail_status" valueReference="4" causality="parameter" variability="fixed" start="2" min="2" max="3" description="2: fmi3Discard, 3: fmi3Error"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2"/>
    <InitialUnknown valueReference="2"/>
  </ModelStructure>
</fmiModelDescription>
