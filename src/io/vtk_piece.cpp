#include "src/io/vtk_piece.hpp"

#include <vtkFieldData.h>
#include <vtkNew.h>
#include <vtkPolyData.h>
#include <vtkStringArray.h>
#include <vtkXMLPolyDataWriter.h>

extern "C" int ghostflip_vtk_write_piece(vtkPolyData* mesh, const char* pipeline, const char* path) {
  vtkNew<vtkPolyData> piece;
  piece->ShallowCopy(mesh);
  vtkNew<vtkFieldData> fd;
  vtkNew<vtkStringArray> pipe;
  pipe->SetName("pipeline");
  pipe->InsertNextValue(pipeline);
  fd->AddArray(pipe);
  piece->SetFieldData(fd);
  vtkNew<vtkXMLPolyDataWriter> w;
  w->SetInputData(piece);
  w->SetFileName(path);
  w->SetDataModeToAppended();
  w->EncodeAppendedDataOff();  // raw binary, zlib-compressed (VTK's default compressor)
  return w->Write() == 1 ? 1 : 0;
}
