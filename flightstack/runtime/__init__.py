"""The onboard runtime: the fixed-rate loop, the commander (modes, arming, setpoints, failsafe), loop statistics and
the vehicle that wires HAL -> estimator -> commander -> controller -> HAL with the GCS link between ticks.

    Vehicle(desc, registry, transport, VehicleConfig(...)).run(first_frame)    (see vehicle.py; `dragon fly`)
    Commander(desc, registry, statustext)                                      (CommandHandler of the GCS link)
    LoopStats(rate_hz), LockstepPacer, RealtimePacer, run_loop                 (stats.py, loop.py)
    SyncPoint / SyncTransport                                                  (sync.py: lockstep with a scripted GCS)
"""
