<?xml version="1.0" encoding="UTF-8" standalone="no"?>
<Scenery>
  <Metric kind="KerrBL"> <Spin> 0. </Spin> </Metric>
  <Screen>
    <Position> 1000. 40.0 1.0471975511965976 0. </Position>
    <Time unit="geometrical_time"> 1000. </Time>
    <FieldOfView> 0.6981317007977318 </FieldOfView>
    <Resolution> 256 </Resolution>
    <AngleKind>Rectilinear</AngleKind>
    <ObserverKind>ZAMO</ObserverKind>
  </Screen>
  <Astrobj kind="FixedStar">
    <Position> 16.048040378812612 2.092667644437325 -3.05522793716431 </Position>
    <Radius> 2.0 </Radius>
    <DeltaMaxOverRadius> 0.1 </DeltaMaxOverRadius>
    <DeltaMaxOverDistance> 0.1 </DeltaMaxOverDistance>
  </Astrobj>
  <Quantities> Intensity Redshift </Quantities>
  <MinimumTime> 0. </MinimumTime>
</Scenery>
