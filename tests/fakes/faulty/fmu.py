from fmus.common.slave import ComponentSlave

from .model import FaultyModel


class Faulty(ComponentSlave):
    model = FaultyModel
