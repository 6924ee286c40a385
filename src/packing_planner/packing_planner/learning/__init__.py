"""The learned policies' data, models and training; the only room that will import torch."""
