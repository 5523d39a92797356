"""Native models (PyTorch): GaussianDream. Imported only by the policies that use them."""
