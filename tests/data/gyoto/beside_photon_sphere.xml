<?xml version="1.0" encoding="UTF-8" standalone="no"?>
<Scenery>
  <Metric kind="KerrBL"> <Spin> 0. </Spin> </Metric>
  <Screen>
    <Position> 1000. 40.0 1.5707963267948966 0. </Position>
    <Time unit="geometrical_time"> 1000. </Time>
    <FieldOfView> 0.3490658503988659 </FieldOfView>
    <Resolution> 256 </Resolution>
    <AngleKind>Rectilinear</AngleKind>
    <ObserverKind>ZAMO</ObserverKind>
  </Screen>
  <Astrobj kind="FixedStar">
    <Position> 5.0 1.5707963267948966 -1.5707963267948966 </Position>
    <Radius> 0.8 </Radius>
    <DeltaMaxOverRadius> 0.1 </DeltaMaxOverRadius>
    <DeltaMaxOverDistance> 0.1 </DeltaMaxOverDistance>
  </Astrobj>
  <Quantities> Intensity Redshift </Quantities>
  <MinimumTime> 0. </MinimumTime>
</Scenery>
