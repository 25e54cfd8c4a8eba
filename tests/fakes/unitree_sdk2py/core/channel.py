from _log import note

FAIL_INIT = False  # a test sets this to simulate an unreachable robot


def ChannelFactoryInitialize(domain_id=0, interface=None):
    if FAIL_INIT:
        raise RuntimeError("dds: no such interface")
    note("unitree", "ChannelFactoryInitialize", domain_id, interface)
