# board:=modbus for the omni scene (8 fibers seg0/f0..f7, one chamber seg0): an example register map
# (docs/modbus.md). A valve terminal with 9 digital outputs (coils 0-7: the fibers' 3/2 valves,
# coil 8: vent all), a proportional pressure regulator and a vacuum regulator on analog outputs
# (holding registers 0, 1), and 10 pressure sensors on analog inputs (input registers 0-9).
# Use it beside the scene file:
#   valve_driver --ros-args --params-file config/scenes/omni.yaml --params-file config/boards/modbus-omni.yaml \
#       -p modbus.host:=192.168.0.20
# A node's own section (this one) wins over -p: the connection parameters are left to -p (defaults in the
# comments); a parameter set here can only be changed in a file given after this one.
/jam/valve_driver:
  ros__parameters:
    board: modbus
    modbus:
      # transport: tcp            # tcp | rtu
      # host: 127.0.0.1           # tcp: the device's address
      # port: 502                 # tcp port
      # serial_port: ""           # rtu: e.g. /dev/ttyUSB0 (with baud 19200 bit/s, parity E, stop_bits 1)
      # device_id: 1              # Modbus unit id
      # timeout: 0.05             # s, one request
      # poll_rate: 100            # Hz, coils and registers read this often
      # link_timeout: 0.1         # s without an answered poll: LINK_SILENT
      # reconnect_period: 0.2     # s
      map:
        signed: false             # counts are uint16
        fibers: [seg0/f0, seg0/f1, seg0/f2, seg0/f3, seg0/f4, seg0/f5, seg0/f6, seg0/f7]
        fiber_coils: [0, 1, 2, 3, 4, 5, 6, 7]                   # 1: sleeve to vacuum, 0: vent
        fiber_pressure_registers: [1, 2, 3, 4, 5, 6, 7, 8]      # input registers
        fiber_pressure_scale: [10.0]      # Pa per count: sensor -100..+100 kPa on 0..20000 counts
        fiber_pressure_offset: [-100000.0]  # Pa at count 0
        chambers: [seg0]
        chamber_setpoint_registers: [0]   # holding register: regulator 0..100 kPa on 0..10000 counts
        chamber_setpoint_scale: [10.0]    # Pa per count
        chamber_setpoint_offset: [0.0]    # Pa at count 0
        chamber_pressure_registers: [0]   # input register, the same sensor type as the sleeves
        chamber_pressure_scale: [10.0]    # Pa per count
        chamber_pressure_offset: [-100000.0]  # Pa at count 0
        vacuum_setpoint_register: 1       # holding register: vacuum regulator 0..-100 kPa on 0..10000 counts
        vacuum_setpoint_scale: [-10.0]    # Pa per count
        vacuum_setpoint_offset: [0.0]     # Pa at count 0
        supply_pressure_register: 9       # input register: vacuum reservoir
        supply_pressure_scale: [10.0]     # Pa per count
        supply_pressure_offset: [-100000.0]  # Pa at count 0
        vent_coil: 8                      # 1: the terminal vents every output
