"""beermat-fmi: flying spinning thin disks as CasADi models and FMI units."""

__version__ = "0.1.0"
