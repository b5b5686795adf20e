"""Tests run with one torch thread: on the 2-core CI machine, pytest-xdist already runs two workers, and a
second thread per worker only oversubscribes the cores (an autoencoder retrain went from 2 s to 39 s)."""

import torch

torch.set_num_threads(1)
