"""The built-in highway simulator (IDM + MOBIL), writing NGSIM's raw format."""
