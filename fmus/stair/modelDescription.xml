<?xml version="1.0" encoding="UTF-8"?>
<!-- A counter stepped by time events (Model Exchange only, FMI 2.0; the C model in stair.c).
     "@GUID@" is set by cosim fmu build. -->
<fmiModelDescription fmiVersion="2.0" modelName="stair" guid="@GUID@"
  description="A counter stepped by time events"
  generationTool="cosim fmu build" variableNamingConvention="structured" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="stair" canGetAndSetFMUstate="true"
    canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true">
    <SourceFiles>
      <File name="fmu_instance.c"/>
      <File name="fmi2_api.c"/>
      <File name="stair.c"/>
    </SourceFiles>
  </ModelExchange>
  <UnitDefinitions>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="10"/>
  <ModelVariables>
    <!-- 1 --> <ScalarVariable name="counter" valueReference="1" causality="output" variability="discrete" initial="exact" description="the step count"><Integer start="1"/></ScalarVariable>
    <!-- 2 --> <ScalarVariable name="period" valueReference="2" causality="parameter" variability="fixed" description="time between events"><Real start="1" unit="s"/></ScalarVariable>
    <!-- 3 --> <ScalarVariable name="stop" valueReference="3" causality="parameter" variability="fixed" description="terminate at this count (0: never)"><Integer start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
