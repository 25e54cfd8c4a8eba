from _log import note

FAIL_INIT = False  # a test sets this to simulate an unreachable robot


def ChannelFactoryInitialize(domain_id=0, interface=None):
    if FAIL_INIT:
        raise RuntimeError("dds: no such interface")
    note("unitree", "ChannelFactoryInitialize", domain_id, interface)

SUBSCRIBERS: dict = {}  # topic -> the handler the product gave `Init`, for a test to call


class ChannelSubscriber:
    def __init__(self, name, msg_type):
        self.name, self.msg_type = name, msg_type

    def Init(self, handler=None, queue_len=0):
        note("unitree", "ChannelSubscriber.Init", self.name)
        SUBSCRIBERS[self.name] = handler
