from fmus.common.slave import ComponentSlave

from .model import ClockModel


class Clock(ComponentSlave):
    model = ClockModel
