"""The daemon on the Go2 compute unit and its nodes: sources, robot back-ends, the bus,
recording and health (see `coego daemon --help`)."""
