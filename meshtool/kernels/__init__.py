"""Pure numeric kernels: arrays in, arrays out. Never import io, pipeline or cli from here."""
