<?xml version="1.0" encoding="UTF-8"?>
<!-- Misbehaves on purpose (FMI 2.0 Co-Simulation): y = x, x' = u; from t >= t_fail doStep
     crashes (mode 1: SIGSEGV, 2: abort), exits the process (3) or hangs (4); fmi2ExitInitializationMode
     hangs (5) or crashes (6); HOSTILE_INSTANTIATE=K in the environment: fmi2Instantiate does
     what mode K does. Tests only. -->
<fmiModelDescription fmiVersion="2.0" modelName="hostile" guid="@GUID@"
  description="Integrator whose doStep crashes, aborts, exits or hangs at t >= t_fail"
  generationTool="cosim fmu build" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="hostile" canHandleVariableCommunicationStepSize="true"
    canNotUseMemoryManagementFunctions="true">
    <SourceFiles>
      <File name="fmu_instance.c"/>
      <File name="fmi2_api.c"/>
      <File name="hostile.c"/>
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>
  <ModelVariables>
    <!-- 1 --> <ScalarVariable name="u" valueReference="1" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <!-- 2 --> <ScalarVariable name="y" valueReference="2" causality="output" variability="continuous" initial="calculated" description="the integral of u"><Real/></ScalarVariable>
    <!-- 3 --> <ScalarVariable name="t_fail" valueReference="3" causality="parameter" variability="tunable" description="doStep misbehaves from this time on"><Real start="0.5" unit="s"/></ScalarVariable>
    <!-- 4 --> <ScalarVariable name="mode" valueReference="4" causality="parameter" variability="tunable" description="0: as the input trigger says, 1 SIGSEGV, 2 abort, 3 exit(0), 4 hang (in doStep), 5 hang, 6 SIGSEGV (in exitInitializationMode)"><Integer start="0" min="0" max="6"/></ScalarVariable>
    <!-- 5 --> <ScalarVariable name="trigger" valueReference="5" causality="input" variability="continuous" description="chooses the mode (rounded) when the parameter mode is 0"><Real start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2" dependencies=""/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
