"""Converters from public RGB-D datasets to capture folders (:mod:`gautoao_core.capture`)."""
