/* stm32f4.ld: an STM32F405/407-like part: 1 MiB flash, 128 KiB SRAM (CCM unused). */
ENTRY(reset_handler)
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 1024K
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}
/* Measured: see firmware/README.md ("Stack") for the high-water mark under QEMU and the
 * interrupt frames added to it. */
_stack_size = 768;
SECTIONS
{
    .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
    .text : { *(.text*) *(.rodata*) . = ALIGN(4); } > FLASH
    .ARM.exidx : { *(.ARM.exidx*) } > FLASH
    _sidata = LOADADDR(.data);
    .data : { _sdata = .; *(.data*) . = ALIGN(4); _edata = .; } > RAM AT > FLASH
    .bss (NOLOAD) : { _sbss = .; *(.bss*) *(COMMON) . = ALIGN(4); _ebss = .; } > RAM
    /* kept across a warm reset (neither copied nor zeroed): the QEMU selftest's boot count */
    .noinit (NOLOAD) : { *(.noinit*) . = ALIGN(4); } > RAM
    .stack (NOLOAD) : { . = ALIGN(8); _sstack = .; . = . + _stack_size; _estack = .; } > RAM
    /DISCARD/ : { *(.ARM.attributes) }
}
