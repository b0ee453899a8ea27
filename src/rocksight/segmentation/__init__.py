"""Rock segmentation: the paper's multimodal seeded region growth (§2.2) and the classic baseline."""

from rocksight.segmentation.baseline import RegionGrowingBaseline
from rocksight.segmentation.growing import grow_regions, grow_regions_bfs, growth_edges
from rocksight.segmentation.multimodal import RockSegmenter
from rocksight.segmentation.result import SegmentationResult

__all__ = ["RegionGrowingBaseline", "RockSegmenter", "SegmentationResult", "grow_regions", "grow_regions_bfs",
           "growth_edges"]
