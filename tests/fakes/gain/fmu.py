from fmus.common.slave import ComponentSlave

from .model import GainModel


class Gain(ComponentSlave):
    model = GainModel
